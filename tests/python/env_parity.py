"""Reference side of the environment parity test (tests/env_parity.rs).

Usage: env_parity.py TASK DIR [VERSION]

Reads DIR/states.f64 (rows of qpos ++ qvel, the explicit episode starts)
and DIR/actions.f64 (rows of act_dim actions), both raw little-endian
float64. Runs Gymnasium's VERSION (v4 by default, or v5) environment for TASK (with its 1000-step time
limit): reset, put the first state, apply the actions in order; whenever an
episode ends, reset and put the next state. Writes

  DIR/starts.f64  one row per episode: the observation after set_state
  DIR/steps.f64   one row per action: obs, reward, terminated, truncated,
                  qpos, qvel
"""

import sys
import warnings

import numpy as np

warnings.filterwarnings("ignore")
import gymnasium as gym  # noqa: E402

ENV_IDS = {"hopper": "Hopper", "walker2d": "Walker2d", "halfcheetah": "HalfCheetah"}


def main():
    task, out = sys.argv[1], sys.argv[2]
    version = sys.argv[3] if len(sys.argv) > 3 else "v4"
    env = gym.make(f"{ENV_IDS[task]}-{version}")
    base = env.unwrapped
    nq, nv = base.model.nq, base.model.nv
    act_dim = env.action_space.shape[0]
    states = np.fromfile(f"{out}/states.f64", dtype="<f8").reshape(-1, nq + nv)
    actions = np.fromfile(f"{out}/actions.f64", dtype="<f8").reshape(-1, act_dim)

    starts, steps = [], []
    next_state = 0

    def start_episode():
        nonlocal next_state
        env.reset(seed=next_state)
        s = states[next_state]
        next_state += 1
        base.set_state(s[:nq].copy(), s[nq:].copy())
        starts.append(base._get_obs())

    start_episode()
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a.copy())
        steps.append(
            np.concatenate(
                [obs, [reward, float(terminated), float(truncated)], base.data.qpos, base.data.qvel]
            )
        )
        if terminated or truncated:
            start_episode()
    np.asarray(starts, dtype="<f8").tofile(f"{out}/starts.f64")
    np.asarray(steps, dtype="<f8").tofile(f"{out}/steps.f64")
    print(f"{task}: {len(actions)} steps, {len(starts)} episodes")


if __name__ == "__main__":
    main()
