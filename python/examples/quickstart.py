"""Train DAC from Python on arrays of your own, act, and read the run folder.

    .venv/bin/python python/examples/quickstart.py

The data: 5,000 steps of a random policy in Gymnasium's Hopper-v4 (any
arrays of the same shapes work); small networks so it runs in seconds.
"""

import gymnasium as gym
import numpy as np

import dac

env = gym.make("Hopper-v4")
rng = np.random.default_rng(0)
rows = {k: [] for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts"]}
obs, _ = env.reset(seed=0)
for t in range(5000):
    a = rng.uniform(-1, 1, 3).astype(np.float32)
    nxt, r, term, trunc, _ = env.step(a)
    for k, v in zip(rows, [obs, a, r, nxt, term, trunc]):
        rows[k].append(v)
    obs = nxt if not (term or trunc) else env.reset(seed=t)[0]

data = dac.Dataset.from_arrays(**{k: np.array(v) for k, v in rows.items()}, env="hopper",
                               folder="runs/python-quickstart-data")
print(data, data.info()["episodes"], "episodes")
model = dac.DAC(seed=0, hidden=64, n_q=4, batch_size=64)
history = model.fit(data, n_steps=1000, eval_every=500, eval_episodes=5, log_dir="runs/python-quickstart")
for row in history["eval"]:
    print(f"step {row['step']:.0f}: mean return {row['mean_return']:.1f}, score {row['normalized_score']:.2f}")
print("actions:", model.predict(np.array(rows["observations"][:2])))
print("Q (mean, std, lcb):", {k: v.round(3) for k, v in model.predict_value(
    np.array(rows["observations"][:2]), np.array(rows["actions"][:2])).items()})
again = dac.DAC.load("runs/python-quickstart")
print("reloaded at step", again.step, "acts the same:",
      np.array_equal(again.predict(np.array(rows["observations"][:2])), dac.DAC.load("runs/python-quickstart").predict(np.array(rows["observations"][:2]))))
