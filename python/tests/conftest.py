"""Shared fixtures: a small hopper dataset from a random policy in
Gymnasium's Hopper-v4 (D4RL layout, named so dac takes it for hopper),
the small learner settings of the Rust tests, and the `dac` binary."""

import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SMALL = dict(
    hidden=16, layers=2, ensemble=2, n_q=2, n_a=2, batch_size=16, actor_ema_start=10, diffusion_steps=3
)


def dac_bin() -> Path:
    return Path(os.environ.get("DAC_BIN", ROOT / "target" / "release" / "dac"))


def run_dac(*args, check=True):
    r = subprocess.run([str(dac_bin()), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"dac {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r


def rollouts(n_rows: int, seed: int = 0, env=None, cut_last: bool = True):
    """`n_rows` steps of a uniform random policy in [-1, 1] in `env`
    (default Hopper-v4): observations, actions, rewards, next observations,
    terminals, timeouts; with `cut_last`, the last row is a timeout."""
    import gymnasium as gym

    env = env if env is not None else gym.make("Hopper-v4")
    act_dim = env.action_space.shape[0]
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    cols = {k: [] for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts"]}
    ep = 0
    while len(cols["rewards"]) < n_rows:
        a = rng.uniform(-1, 1, act_dim).astype(np.float32)
        nxt, r, term, trunc, _ = env.step(a)
        for k, v in zip(cols, [obs, a, r, nxt, term, trunc]):
            cols[k].append(v)
        obs = nxt
        if term or trunc:
            ep += 1
            obs, _ = env.reset(seed=seed + ep)
    if cut_last:
        # The last row ends the stream as a timeout (D4RL files cut there too).
        cols["timeouts"][-1] = True
    return {
        "observations": np.array(cols["observations"], np.float32),
        "actions": np.array(cols["actions"], np.float32),
        "rewards": np.array(cols["rewards"], np.float32),
        "next_observations": np.array(cols["next_observations"], np.float32),
        "terminals": np.array(cols["terminals"], bool),
        "timeouts": np.array(cols["timeouts"], bool),
    }


@pytest.fixture(scope="session")
def hopper_file(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("data")
    path = d / "hopper-medium-v2.hdf5"
    cols = rollouts(1500)
    with h5py.File(path, "w") as f:
        for k, v in cols.items():
            f.create_dataset(k, data=v)
    return path


@pytest.fixture(scope="session")
def small_toml(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("cfg") / "small.toml"
    p.write_text("".join(f"{k} = {v}\n" for k, v in SMALL.items()))
    return p
