"""Gymnasium's offscreen frames/s for the tasks `dac-bench --render` times
(BENCHMARKS.md, "Rendering"): Hopper-v4, Walker2d-v4, HalfCheetah-v4,
AntMaze_UMaze-v4, AdroitHandPen-v1 and FrankaKitchen-v1 through gym.make
with render_mode="rgb_array" at the given size, MUJOCO_GL=egl, on the test
venv's MuJoCo 3.17.0. A frame is a step with a seeded uniform random
action and a render() (resets included); one thread, median of five
windows with min and max, as `dac-bench --render` measures.

Usage: .venv/bin/python scripts/gym_render_fps.py [SECONDS_PER_WINDOW] [SIZE]
"""

import os
import sys
import tempfile
import warnings

warnings.filterwarnings("ignore")
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))

import gymnasium as gym  # noqa: E402
import gymnasium_robotics  # noqa: E402
import gymnasium_robotics.envs.franka_kitchen.franka_env  # noqa: E402,F401

from hand_reference import patch_joint_helpers  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gym_env_steps import rate  # noqa: E402


def main():
    os.chdir(tempfile.gettempdir())  # MuJoCo's Python bindings log to ./MUJOCO_LOG.TXT
    window = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    w, h = (int(v) for v in (sys.argv[2] if len(sys.argv) > 2 else "480x480").split("x"))
    gym.register_envs(gymnasium_robotics)
    patch_joint_helpers()
    tasks = ["microwave", "kettle", "light switch", "slide cabinet"]
    kw = dict(render_mode="rgb_array", width=w, height=h)
    print(f"Gymnasium frames/s at {w}x{h} (step + render):")
    print("| environment | median | min | max |")
    print("|---|---|---|---|")
    for name, extra in [("Hopper-v4", {}), ("Walker2d-v4", {}), ("HalfCheetah-v4", {}),
                        ("AntMaze_UMaze-v4", {}), ("AdroitHandPen-v1", {}),
                        ("FrankaKitchen-v1", {"tasks_to_complete": tasks})]:
        env = gym.make(name, **kw, **extra)
        med, lo, hi = rate(env, window, render=True)
        print(f"| {name} | {med:.1f} | {lo:.1f} | {hi:.1f} |")
        env.close()


if __name__ == "__main__":
    main()
