"""Evaluates an authors' learner that `equal_steps.py --checkpoint` saved,
as their eval.py evaluates: `sample_actions(obs, temperature=0)` (their
acting rule at evaluation: the candidates' best by Q), the action clipped to
[-1, 1], whole episodes in Gymnasium's MuJoCo task, the D4RL-normalised
score of the mean return.

    .venv-authors/bin/python scripts/authors/evaluate.py AUTHORS_CHECKOUT FILE.hdf5 CKPT \
        [--seed S] [--steps N] [--preset hopper-medium] [--env Hopper-v4] [--episodes 10]

FILE, --seed, --steps and --preset are the equal-steps run's (the learner
is rebuilt as that run built it, then given the saved state). Episode k
resets with seed k (Gymnasium's generator, not dac's: the same task law,
other starting states than `dac train`'s evaluations). The venv needs
gymnasium 1.4.0 and mujoco 3.17.0 besides the JAX packages
(`.venv-authors/bin/pip install .deps/wheels/gymnasium-*.whl
.deps/wheels/mujoco-*.whl imageio packaging`). Prints one JSON line.
"""

import argparse
import json
import os
import sys
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from equal_steps import build_learner, restore  # noqa: E402

# D4RL's reference returns (random, expert) of the locomotion tasks.
REFS = {"Hopper": (-20.272305, 3234.3), "Walker2d": (1.629008, 4592.3), "HalfCheetah": (-280.178953, 12135.0)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkout")
    ap.add_argument("file")
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="hopper-medium")
    ap.add_argument("--log-every", type=int, default=100)
    ap.add_argument("--env", default="Hopper-v4")
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    import gymnasium as gym

    learner, ds = build_learner(args)
    step, _ = restore(args.checkpoint, learner, ds, args)
    env = gym.make(args.env)
    returns = []
    for k in range(args.episodes):
        obs, _ = env.reset(seed=k)
        total, done = 0.0, False
        while not done:
            action = np.asarray(learner.sample_actions(obs, temperature=0))
            obs, r, term, trunc, _ = env.step(np.clip(action.reshape(-1), -1, 1))
            total += float(r)
            done = term or trunc
        returns.append(total)
    lo, hi = REFS[args.env.split("-")[0]]
    mean = float(np.mean(returns))
    print(json.dumps({
        "step": step, "seed": args.seed, "env": args.env, "episodes": args.episodes,
        "mean_return": mean, "std_return": float(np.std(returns)),
        "normalized_score": 100 * (mean - lo) / (hi - lo), "returns": returns,
    }))


if __name__ == "__main__":
    main()
