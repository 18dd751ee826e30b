"""Gymnasium's own pictures of given states, for tests/it/record.rs.

Usage: render_reference.py SPEC.json

SPEC holds cases {env_id, kwargs, width, height, follow, frames}: each frame
{qpos, qvel[, target_quat], out}. Per case the environment is made with
gym.make(env_id, render_mode="rgb_array", width=..., height=..., **kwargs)
and reset(seed=0); each frame's state is put in (set_state; the pen's
set_env_state with its target orientation) and rendered by the
environment's own MujocoRenderer, the raw RGB bytes (rows top first)
written to `out`.

The first frame is rendered as Gymnasium renders it (its viewer is made
then: the free camera's point looked at is the median of the geoms'
positions unless the task's default_camera_config sets it). For a case
with `follow` = body b, later frames move that point in x and y by the
body's centre-of-mass displacement since the first frame, which is what
dac's camera does (docs/ALGORITHM.md section 13); everything else about
the picture is Gymnasium's.
"""

import json
import os
import sys
import warnings

warnings.filterwarnings("ignore")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import gymnasium as gym  # noqa: E402


def make(case):
    if case["env_id"] in ("AdroitHandPen-v1", "FrankaKitchen-v1"):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    if case["env_id"] == "FrankaKitchen-v1":
        # Its joint helpers need the same mending as in the kitchen's parity
        # reference (mujoco 3.17 with numpy 2).
        import gymnasium_robotics.envs.franka_kitchen.franka_env  # noqa: F401
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from hand_reference import patch_joint_helpers

        patch_joint_helpers()
    return gym.make(case["env_id"], render_mode="rgb_array", width=case["width"],
                    height=case["height"], **case.get("kwargs", {}))


def main():
    spec = json.load(open(sys.argv[1]))
    for case in spec["cases"]:
        env = make(case)
        env.reset(seed=0)
        base = env.unwrapped
        sim = getattr(base, "robot_env", base)
        follow = case.get("follow")
        origin = None
        for frame in case["frames"]:
            qpos = np.array(frame["qpos"], dtype=np.float64)
            qvel = np.array(frame["qvel"], dtype=np.float64)
            if "target_quat" in frame:
                base.set_env_state({"qpos": qpos, "qvel": qvel,
                                    "desired_orien": np.array(frame["target_quat"])})
            else:
                sim.set_state(qpos, qvel)
            if origin is not None and follow is not None:
                cam = sim.mujoco_renderer.viewer.cam
                now = sim.data.subtree_com[follow][:2]
                cam.lookat[:2] = origin[0][:2] + (now - origin[1])
            img = env.render()
            if origin is None and follow is not None:
                cam = sim.mujoco_renderer.viewer.cam
                origin = (np.array(cam.lookat), sim.data.subtree_com[follow][:2].copy())
            assert img.shape == (case["height"], case["width"], 3), img.shape
            with open(frame["out"], "wb") as f:
                f.write(np.ascontiguousarray(img, dtype=np.uint8).tobytes())
        env.close()


if __name__ == "__main__":
    main()
