"""Reference side of the AntMaze parity test (tests/it/antmaze_parity.rs).

Usage: antmaze_reference.py IN.json OUT.json

IN.json: {"flavour": "gym" | "d4rl", "maze": "umaze" | "medium" | "large",
          "make": {"id": ..., "kwargs": {...}, "max_episode_steps": n},
          "cases": [{"qpos": [15], "qvel": [14], "goal": [2],
                     "actions": [[8], ...]}, ...]}

gym: gymnasium-robotics 1.4.2's environment made with
gym.make(make.id, max_episode_steps=..., **make.kwargs) (the map, flags,
reward and time limit exactly as the Rust spec holds them, as a Minari
dataset's env_spec gives them), reset, then the case's qpos, qvel and goal
put in place. The model info adds the maze's goal and reset locations in
gymnasium-robotics' order. d4rl: D4RL's antmaze rules (D4RL's ant model with the
maze boxes added to its worldbody, actions scaled to the +-30 controls,
five MuJoCo steps, success radius 0.5, termination at the goal, time
limits 700 / 1000), written here over the mujoco 3.17.0 bindings.

Each case is stepped until its actions run out or the episode ends.
OUT.json: {"model": {...structure...}, "cases": [[{obs, achieved_goal,
desired_goal, reward, terminated, truncated, success, qpos, qvel}, ...]]}
"""

import json
import os
import sys
import warnings
import xml.etree.ElementTree as ET

import numpy as np

warnings.filterwarnings("ignore")

import mujoco  # noqa: E402

# D4RL's maps: 1 wall, 0 free, R start, G goal.
D4RL_MAPS = {
    "umaze": ["11111", "1R001", "11101", "1G001", "11111"],
    "medium": ["11111111", "1R011001", "10010001", "11000111",
               "10010001", "10100101", "10001G01", "11111111"],
    "large": ["111111111111", "1R0001000001", "101101010101", "100000010001",
              "101111011101", "100101000001", "110101010111", "100100010G01",
              "111111111111"],
}
LIMITS = {"umaze": 700, "medium": 1000, "large": 1000}


def model_info(model):
    blocks = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("block_"):
            blocks.append({"name": name, "pos": model.geom_pos[g].tolist(),
                           "size": model.geom_size[g].tolist()})
    return {"nq": int(model.nq), "nv": int(model.nv), "nu": int(model.nu),
            "ngeom": int(model.ngeom), "timestep": float(model.opt.timestep),
            "integrator": int(model.opt.integrator),
            "gear": model.actuator_gear[:, 0].tolist(),
            "ctrlrange": model.actuator_ctrlrange.tolist(), "blocks": blocks}


class D4rlAntMaze:
    """D4RL's antmaze step rules over the mujoco bindings."""

    def __init__(self, maze):
        path = os.path.join(os.environ["DAC_MUJOCO_ASSETS"], "d4rl_ant.xml")
        tree = ET.parse(path)
        world = tree.find(".//worldbody")
        rows = D4RL_MAPS[maze]
        ri, rj = next((i, r.index("R")) for i, r in enumerate(rows) if "R" in r)
        tx, ty = rj * 4.0, ri * 4.0
        for i, row in enumerate(rows):
            for j, c in enumerate(row):
                if c == "1":
                    ET.SubElement(world, "geom", name="block_%d_%d" % (i, j),
                                  pos="%f %f %f" % (j * 4.0 - tx, i * 4.0 - ty, 1.0),
                                  size="%f %f %f" % (2.0, 2.0, 1.0), type="box",
                                  contype="1", conaffinity="1", rgba="0.7 0.5 0.3 1.0")
        self.model = mujoco.MjModel.from_xml_string(ET.tostring(tree.getroot(), encoding="unicode"))
        self.data = mujoco.MjData(self.model)
        self.limit = LIMITS[maze]

    def start(self, qpos, qvel, goal):
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        self.goal = np.array(goal)
        self.t = 0

    def step(self, a):
        lb, ub = self.model.actuator_ctrlrange[:, 0], self.model.actuator_ctrlrange[:, 1]
        self.data.ctrl[:] = np.clip(lb + (np.asarray(a) + 1.0) / 2.0 * (ub - lb), lb, ub)
        for _ in range(5):
            mujoco.mj_step(self.model, self.data)
        self.t += 1
        xy = self.data.qpos[:2]
        success = bool(np.linalg.norm(xy - self.goal) <= 0.5)
        return {"obs": np.concatenate([self.data.qpos, self.data.qvel]).tolist(),
                "achieved_goal": xy.tolist(), "desired_goal": self.goal.tolist(),
                "reward": 1.0 if success else 0.0, "terminated": success,
                "truncated": self.t >= self.limit, "success": success,
                "qpos": self.data.qpos.tolist(), "qvel": self.data.qvel.tolist()}


def run_gym(spec):
    import gymnasium as gym
    import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)
    make = spec["make"]
    env = gym.make(make["id"], max_episode_steps=make["max_episode_steps"], **make["kwargs"])
    base = env.unwrapped
    out = []
    resets = []
    for s in range(spec.get("resets", 0)):
        obs, _ = env.reset(seed=s)
        resets.append({"obs": np.concatenate([obs["achieved_goal"], obs["observation"]]).tolist(),
                       "goal": base.goal.tolist()})
    for k, case in enumerate(spec["cases"]):
        env.reset(seed=k)
        base.goal = np.array(case["goal"], dtype=np.float64)
        base.update_target_site_pos()
        base.ant_env.set_state(np.array(case["qpos"]), np.array(case["qvel"]))
        rows = []
        for a in case["actions"]:
            obs, r, term, trunc, info = env.step(np.array(a, dtype=np.float64))
            d = base.ant_env.data
            rows.append({"obs": np.concatenate([obs["achieved_goal"], obs["observation"]]).tolist(),
                         "achieved_goal": obs["achieved_goal"].tolist(),
                         "desired_goal": base.goal.tolist(),
                         "reward": float(r), "terminated": bool(term), "truncated": bool(trunc),
                         "success": bool(info["success"]),
                         "qpos": d.qpos.tolist(), "qvel": d.qvel.tolist()})
            if term or trunc:
                break
        out.append(rows)
    info = model_info(base.ant_env.model)
    info["goal_cells"] = [np.asarray(p).tolist() for p in base.maze.unique_goal_locations]
    info["reset_cells"] = [np.asarray(p).tolist() for p in base.maze.unique_reset_locations]
    info["resets"] = resets
    return info, out


def run_d4rl(spec):
    env = D4rlAntMaze(spec["maze"])
    out = []
    for case in spec["cases"]:
        env.start(case["qpos"], case["qvel"], case["goal"])
        rows = []
        for a in case["actions"]:
            row = env.step(a)
            rows.append(row)
            if row["terminated"] or row["truncated"]:
                break
        out.append(rows)
    return model_info(env.model), out


def main():
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    model, cases = run_gym(spec) if spec["flavour"] == "gym" else run_d4rl(spec)
    with open(sys.argv[2], "w") as f:
        json.dump({"model": model, "cases": cases, "resets": model.pop("resets", [])}, f)


if __name__ == "__main__":
    main()
