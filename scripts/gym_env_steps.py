"""gymnasium-robotics 1.4.2's steps/s for the tasks dac simulates beside
them (BENCHMARKS.md, "Environment steps/s"): AdroitHandPen-v1 and
FrankaKitchen-v1 (the complete/partial tasks) through gym.make, wrappers
included, on the test venv's MuJoCo 3.17.0; one thread, seeded uniform
random actions, resets included, median of five windows with min and max,
as `dac-bench --env-steps` measures.

Usage: .venv/bin/python scripts/gym_env_steps.py [SECONDS_PER_WINDOW]
"""

import os
import sys
import time
import warnings

warnings.filterwarnings("ignore")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))

import gymnasium as gym  # noqa: E402
import gymnasium_robotics  # noqa: E402

from hand_reference import patch_joint_helpers  # noqa: E402


def rate(env, window, render=False):
    """Steps/s in five windows (median, min, max); with `render`, each step
    followed by env.render() (the first render made before the windows)."""
    env.action_space.seed(1)
    env.reset(seed=0)
    if render:
        env.render()
    episode = 0
    rates = []
    for _ in range(5):
        t0 = time.perf_counter()
        n = 0
        while time.perf_counter() - t0 < window:
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                episode += 1
                env.reset(seed=episode)
            if render:
                env.render()
            n += 1
        rates.append(n / (time.perf_counter() - t0))
    rates.sort()
    return rates[2], rates[0], rates[4]


def main():
    window = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    gym.register_envs(gymnasium_robotics)
    patch_joint_helpers()
    tasks = ["microwave", "kettle", "light switch", "slide cabinet"]
    print("| environment | median | min | max |")
    print("|---|---|---|---|")
    for name, env in [("AdroitHandPen-v1", gym.make("AdroitHandPen-v1")),
                      ("FrankaKitchen-v1", gym.make("FrankaKitchen-v1", tasks_to_complete=tasks))]:
        med, lo, hi = rate(env, window)
        print(f"| {name} | {med:,.0f} | {lo:,.0f} | {hi:,.0f} |")


if __name__ == "__main__":
    main()
