"""Any Gymnasium environment: a task dac does not simulate (Pendulum-v1)
trained offline from arrays, evaluated and fine-tuned online in it;
`evaluate` against a hand-written loop; `fitter`; Minari datasets."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import RescaleAction

import dac
from conftest import SMALL, rollouts


def pendulum():
    return RescaleAction(gym.make("Pendulum-v1"), -1.0, 1.0)


def pendulum_data(n=2000, seed=0):
    return rollouts(n, seed, env=pendulum(), cut_last=False)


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
    native = m.evaluate(n_episodes=4)
    gymnasium = m.evaluate(lambda: dac.start_like_dac(gym.make("Hopper-v4")), n_episodes=4)
    # Same policy, seeds and starts, the same MuJoCo: the same episodes.
    for a, b in zip(native["episodes"], gymnasium["episodes"]):
        assert a["seed"] == b["seed"] and a["length"] == b["length"], (a, b)
        assert a["ret"] == pytest.approx(b["ret"], rel=1e-6, abs=1e-6)
    assert gymnasium["score"] == pytest.approx(native["score"], rel=1e-6)
    # Unwrapped, the same seeds start elsewhere.
    plain = m.evaluate(lambda: gym.make("Hopper-v4"), n_episodes=4)
    assert any(a["ret"] != b["ret"] for a, b in zip(native["episodes"], plain["episodes"]))
    with pytest.raises(ValueError, match="not one of dac's locomotion tasks"):
        dac.start_like_dac(gym.make("Pendulum-v1"))


def test_bad_environments_are_one_line_errors(pendulum_run):
    model, _, _ = pendulum_run
    with pytest.raises(ValueError, match="observations of 11 and actions of 3 values, the model 3 and 1"):
        model.evaluate(lambda: gym.make("Hopper-v4"), n_episodes=1)
    with pytest.raises(ValueError, match="1-d Box"):
        model.evaluate(lambda: gym.make("CartPole-v1"), n_episodes=1)


class _Endless:
    """Pendulum's dynamics without a time limit or spec (gym.make's
    TimeLimit taken off), and optionally a fault at step `fault_at`:
    KeyboardInterrupt (as Ctrl-C raises it in Python code) or a NaN
    observation."""

    def __init__(self, fault=None, fault_at=0):
        self.inner = RescaleAction(gym.make("Pendulum-v1").unwrapped, -1.0, 1.0)
        self.action_space = self.inner.action_space
        self.observation_space = self.inner.observation_space
        self.fault, self.fault_at, self.t = fault, fault_at, 0

    def reset(self, seed=None):
        self.t = 0
        return self.inner.reset(seed=seed)

    def step(self, a):
        self.t += 1
        obs, r, term, trunc, info = self.inner.step(a)
        if self.fault is not None and self.t == self.fault_at:
            if self.fault == "ctrl-c":
                raise KeyboardInterrupt
            obs = obs.copy()
            obs[1] = np.nan
        return obs, r, term, trunc, info


def test_an_environment_without_a_time_limit_has_bounded_episodes(pendulum_run):
    model, _, _ = pendulum_run
    ev = model.evaluate(lambda: _Endless(), n_episodes=1, seed=3)
    assert [e["length"] for e in ev["episodes"]] == [dac.DEFAULT_MAX_EPISODE_STEPS]
    ev = model.evaluate(lambda: _Endless(), n_episodes=2, seed=3, max_episode_steps=37)
    assert [e["length"] for e in ev["episodes"]] == [37, 37]
    # Pendulum's own 200-step limit stays its limit.
    assert model.evaluate(pendulum, n_episodes=1, seed=3)["episodes"][0]["length"] == 200
    with pytest.raises(ValueError, match="max_episode_steps=100001: must be in 1..=100000"):
        model.evaluate(lambda: _Endless(), n_episodes=1, max_episode_steps=dac.MAX_EPISODE_STEPS + 1)


def test_ctrl_c_in_an_evaluation_raises_keyboard_interrupt(pendulum_run):
    model, _, _ = pendulum_run
    with pytest.raises(KeyboardInterrupt):
        model.evaluate(lambda: _Endless("ctrl-c", 5), n_episodes=2, seed=3)


def test_a_non_finite_observation_is_refused_naming_the_step(pendulum_run):
    model, _, _ = pendulum_run
    with pytest.raises(dac.DacError, match="non-finite observation at step 4"):
        model.evaluate(lambda: _Endless("nan", 4), n_episodes=1, seed=3)


def _record(root, dataset_id, data_format, episodes=6, seed=0):
    """A Hopper-v5 dataset of random actions by Minari's own DataCollector."""
    import os

    os.environ["MINARI_DATASETS_PATH"] = str(root)
    import minari
    from minari import DataCollector

    env = DataCollector(gym.make("Hopper-v5"), data_format=data_format)
    env.action_space.seed(seed)
    for e in range(episodes):
        env.reset(seed=seed + e)
        while True:
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                break
    env.create_dataset(dataset_id=dataset_id, algorithm_name="random", author="dac tests",
                       author_email="none", code_permalink="python/tests/test_envs.py")
    return minari.load_dataset(dataset_id)


def test_minari_datasets_read_as_the_file_reader_reads_them(tmp_path):
    h5 = _record(tmp_path, "mujoco/hopper/random-v0", "hdf5")
    arrow = _record(tmp_path, "mujoco/hopper/arrow-v0", "arrow")
    from_minari = dac.Dataset.from_minari(h5)
    folder = tmp_path / "mujoco" / "hopper" / "random-v0"
    from_file = dac.Dataset.from_file(folder / "data" / "main_data.hdf5")
    a, b = from_minari.info(), from_file.info()
    assert a == b and a["rows"] > 0
    # Minari's arrow storage, which the HDF5 reader cannot read: read
    # episode by episode into the same view.
    from_arrow = dac.Dataset.from_minari(arrow, folder=tmp_path / "arrays")
    c = from_arrow.info()
    for k in ["rows", "transitions", "episodes", "obs_dim", "act_dim", "terminals", "timeouts"]:
        assert c[k] == a[k], (k, c[k], a[k])
    for k in ["min", "mean", "max"]:
        assert c["return"][k] == pytest.approx(a["return"][k], rel=1e-6)
    # The same arrays through from_arrays give the same dataset again.
    cols = {k: [] for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts"]}
    for ep in h5.iterate_episodes():
        cols["observations"].append(ep.observations[:-1])
        cols["next_observations"].append(ep.observations[1:])
        cols["actions"].append(ep.actions)
        cols["rewards"].append(ep.rewards)
        cols["terminals"].append(ep.terminations)
        cols["timeouts"].append(ep.truncations)
    d = dac.Dataset.from_arrays(**{k: np.concatenate(v) for k, v in cols.items()}, env="hopper",
                                folder=tmp_path / "arrays2").info()
    for k in ["rows", "transitions", "episodes", "terminals", "timeouts"]:
        assert d[k] == a[k], k
