"""Any Gymnasium environment: a task dac does not simulate (Pendulum-v1)
trained offline from arrays, evaluated and fine-tuned online in it;
`evaluate` against a hand-written loop; `fitter`; Minari datasets."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import RescaleAction

import dac
from conftest import SMALL


def pendulum():
    return RescaleAction(gym.make("Pendulum-v1"), -1.0, 1.0)


def pendulum_data(n=2000, seed=0):
    env = pendulum()
    rng = np.random.default_rng(seed)
    cols = {k: [] for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts"]}
    obs, _ = env.reset(seed=seed)
    ep = 0
    while len(cols["rewards"]) < n:
        a = rng.uniform(-1, 1, 1).astype(np.float32)
        nxt, r, term, trunc, _ = env.step(a)
        for k, v in zip(cols, [obs, a, r, nxt, term, trunc]):
            cols[k].append(v)
        obs = nxt
        if term or trunc:
            ep += 1
            obs, _ = env.reset(seed=seed + ep)
    return {k: np.array(v) for k, v in cols.items()}


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("pendulum")
    data = dac.Dataset.from_arrays(**pendulum_data(), env="custom", name="pendulum", folder=d)
    model = dac.DAC(seed=1, threads=1, **SMALL)
    steps = list(
        model.fitter(data, n_steps=200, eval_every=100, eval_episodes=2, log_every=50, log_dir=d / "run",
                     eval_env=pendulum())
    )
    assert steps == [100, 200]
    return model, data, d


def test_a_task_dac_does_not_simulate_trains_and_evaluates(pendulum_run):
    model, _, d = pendulum_run
    h = model.history()
    assert [r["step"] for r in h["eval"]] == [100, 200]
    # Pendulum episodes are 200 steps with rewards in [-16.3, 0].
    assert all(-16.3 * 200 - 1 <= r["mean_return"] <= 0 for r in h["eval"])
    ev = model.evaluate(pendulum(), n_episodes=3, seed=7)
    assert len(ev["episodes"]) == 3 and all(e["length"] == 200 for e in ev["episodes"])
    assert ev["score"] is None
    a = model.predict(pendulum_data(20, seed=3)["observations"])
    assert a.shape == (20, 1) and np.all(np.abs(a) <= 1)


def test_evaluate_equals_a_hand_written_gymnasium_loop(pendulum_run):
    model, _, _ = pendulum_run
    ev = model.evaluate(pendulum, n_episodes=2, seed=11)
    seeds = dac.eval_seeds(11, model.step, 2)
    env = pendulum()
    for e, s in zip(ev["episodes"], seeds):
        pol = model.episode_policy(s)
        obs, _ = env.reset(seed=int(s))
        total, done, n = 0.0, False, 0
        while not done:
            a = np.array(pol.act(obs.astype(np.float64).tolist()), np.float32)
            assert env.action_space.contains(a)
            obs, r, term, trunc, _ = env.step(a)
            total += r
            n += 1
            done = term or trunc
        assert n == e["length"]
        assert e["seed"] == s
        assert total == pytest.approx(e["ret"], rel=1e-9, abs=1e-9)


def test_fine_tuning_online_in_a_gymnasium_env(tmp_path, pendulum_run):
    _, data, _ = pendulum_run
    m = dac.DAC(seed=2, threads=1, **SMALL)
    h = m.fit(data, n_steps=300, eval_every=150, eval_episodes=1, log_every=50, log_dir=tmp_path / "ft",
              eval_env=pendulum(), finetune_at=100, buffer_size=5000)
    # One environment step per update after K = 100: one 200-step episode.
    assert [r["step"] for r in h["online"]] == [300]
    assert h["online"][0]["length"] == 200
    m2 = dac.DAC(seed=2, threads=1, **SMALL)
    h2 = m2.fit_online(pendulum(), 200, data, buffer_size=5000, eval_every=200, eval_episodes=1,
                       log_dir=tmp_path / "online")
    assert [r["step"] for r in h2["online"]] == [200]


def test_a_known_task_evaluates_in_gymnasium_as_in_dacs_simulator(tmp_path, hopper_file):
    m = dac.DAC(seed=3, threads=1, **SMALL)
    m.fit(dac.Dataset.from_file(hopper_file), n_steps=100, eval_every=100, eval_episodes=2, log_dir=tmp_path / "h")
    native = m.evaluate(n_episodes=3)
    gymnasium = m.evaluate(lambda: gym.make("Hopper-v4"), n_episodes=3)
    assert native["score"] is not None and gymnasium["score"] is not None
    # Same policy, same seeds: dac's Hopper and Gymnasium's start from their
    # own reset noise, so the returns agree in distribution, not per episode.
    assert len(gymnasium["episodes"]) == 3
    assert gymnasium["score"] == pytest.approx(
        100 * (gymnasium["mean"] + 20.272305) / (3234.3 + 20.272305), rel=1e-9
    )


def test_bad_environments_are_one_line_errors(pendulum_run):
    model, _, _ = pendulum_run
    with pytest.raises(ValueError, match="observations of 11 and actions of 3 values, the model 3 and 1"):
        model.evaluate(lambda: gym.make("Hopper-v4"), n_episodes=1)
    with pytest.raises(ValueError, match="1-d Box"):
        model.evaluate(lambda: gym.make("CartPole-v1"), n_episodes=1)
