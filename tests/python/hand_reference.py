"""Reference side of the Adroit pen / Franka kitchen parity test.

Usage: hand_reference.py IN.json OUT.json

IN.json: {"task": "pen" | "kitchen", "flavour": "d4rl" | "gym",
          "max_episode_steps": n,
          "tasks": [names],                      (kitchen only)
          "cases": [{"qpos": [..], "qvel": [..],
                     "target_quat": [4],         (pen only)
                     "noise": [[..], ..],        (kitchen only)
                     "actions": [[..], ..]}, ..]}

Each case: reset, put the case's state in place, then step with the actions
until they run out or the episode ends (terminated or truncated).

OUT.json: {"model": {...structure...},
           "cases": [{"start_obs": [..], "rows": [row, ..]}, ..]}
row: {"obs", "reward", "terminated", "truncated", "success", "qpos", "qvel"}
plus, for the kitchen, "completed" (tasks completed at this step, sorted) and
"remaining" (tasks still to do after the step, sorted); the gym kitchen adds
"obs_dict" (the 59-vector "observation" alone), and every kitchen case adds
"reset_obs" (the observation made at reset, from noise[0]).
"model": nq, nv, nu, nmocap, timestep, integrator, actuator_ctrlrange,
actuator_gainprm / actuator_biasprm (first 3 columns, after any change the
environment makes), iterations, noslip_iterations; the pen adds "eps_ball"
(site_pos of the eps_ball site, a world site) and "target_pos" (body_pos of
the "target" body); the kitchen adds "pedestal" {contype, conaffinity} (the
cylinder geom of size (0.12, 0.9) in the body at (0, 0, 1.8)) and "init_qpos".

Pen (adroit_pen.xml, frame skip 5, 45-vector observation):
  gym: gymnasium-robotics 1.4.2's AdroitHandPen-v1 made with
  gym.make(id, max_episode_steps=n); reset(seed=0), then set_env_state with
  the case's qpos, qvel and target quaternion; terminated is always False.
  d4rl: D4RL's PenEnvV0 rules written here over the mujoco bindings: the same
  model with the actuator gains changed as PenEnvV0 does (wrist kp 10, hand
  kp 1), the target quaternion put in model.body_quat, actions scaled about
  the middle of the control ranges, termination when the pen's z < 0.075,
  truncation (when not terminated) at step n.

Kitchen (frame skip 40, dt 0.08): the observation noise is given by the case:
"noise" holds one array of U(-1, 1) draws per observation, in order: noise[0]
for the observation at reset, noise[1] for the one made after the case state
is put in place (start_obs), noise[k + 2] for the one after step k.
  gym: gymnasium-robotics 1.4.2's FrankaKitchen-v1 made with
  gym.make(id, tasks_to_complete=tasks, max_episode_steps=n). Its joint helpers
  get_joint_qpos / get_joint_qvel fail under mujoco 3.17 + numpy 2 (a numpy
  int is not "in" a tuple of mjtJoint members) and are replaced by versions
  comparing ints. robot_env.np_random is replaced by a feed returning the
  case's draws; each observation takes 59 (robot qpos 9, robot qvel 9, object
  qpos 21, object qvel 20). "obs" is gymnasium's flatten of the Dict
  observation (keys sorted: achieved_goal, desired_goal - their tasks sorted -
  then observation).
  d4rl: D4RL's KitchenBase / KitchenV0 / Robot_VelAct rules written here over
  the mujoco bindings, on kitchen_env_model_d4rl.xml (the gymnasium-robotics
  model with the robot pedestal made non-colliding, which scripts/setup.sh
  writes next to the original). Each observation takes 60 draws (robot qpos 9,
  robot qvel 9, object qpos 21 = qpos[9:30], object qvel 21 = qvel[8:29]),
  scaled by 0.1 * D4RL's franka_config amplitudes. The 60-vector observation
  is noisy qpos[:9] | noisy qpos[9:30] | the 30-vector goal. The next action is
  relative to the last observation's noisy robot qpos. Task completion is
  tested on the noisy object qpos; D4RL's 5 extra cache-refresh observations
  at reset take no draws from the case (only their values would differ and
  they are never used).
"""

import json
import os
import sys
import warnings

import numpy as np

warnings.filterwarnings("ignore")

import mujoco  # noqa: E402

# The model folder scripts/setup.sh fills, as dac looks it up.
ASSETS = os.environ.get("DAC_MUJOCO_ASSETS") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", ".deps", "mujoco", "assets")
PEN_XML = os.path.join(ASSETS, "gymnasium_robotics", "adroit_hand", "adroit_pen.xml")
KITCHEN_DIR = os.path.join(ASSETS, "gymnasium_robotics", "kitchen_franka", "kitchen_assets")
KITCHEN_D4RL_XML = os.path.join(KITCHEN_DIR, "kitchen_env_model_d4rl.xml")

PEN_FRAME_SKIP = 5
KITCHEN_FRAME_SKIP = 40

TASK_QPOS = {
    "bottom burner": [11, 12],
    "top burner": [15, 16],
    "light switch": [17, 18],
    "slide cabinet": [19],
    "hinge cabinet": [20, 21],
    "microwave": [22],
    "kettle": [23, 24, 25, 26, 27, 28, 29],
}
TASK_GOAL = {
    "bottom burner": [-0.88, -0.01],
    "top burner": [-0.92, -0.01],
    "light switch": [-0.69, -0.05],
    "slide cabinet": [0.37],
    "hinge cabinet": [0.0, 1.45],
    "microwave": [-0.75],
    "kettle": [-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
}
COMPLETE_BELOW = 0.3

KITCHEN_INIT_QPOS = [
    1.48388023e-01, -1.76848573e00, 1.84390296e00, -2.47685760e00, 2.60252026e-01,
    7.12533105e-01, 1.59515394e00, 4.79267505e-02, 3.71350919e-02, -2.66279850e-04,
    -5.18043486e-05, 3.12877220e-05, -4.51199853e-05, -3.90842156e-06, -4.22629655e-05,
    6.28065475e-05, 4.04984708e-05, 4.62730939e-04, -2.26906415e-04, -4.65501369e-04,
    -6.44129196e-03, -1.77048263e-03, 1.08009684e-03, -2.69397440e-01, 3.50383255e-01,
    1.61944683e00, 1.00618764e00, 4.06395120e-03, -6.62095997e-03, -2.68278933e-04,
]

# D4RL's franka_config.xml, entries qpos0..qpos29 (the 30 dofs of KitchenV0).
D4RL_POS_AMP = np.array([0.1] * 9 + [0.005] * 2 + [0.0005] * 6 + [0.005] * 3
                        + [0.1] * 3 + [0.005] * 3 + [0.1] * 3 + [0.005])
D4RL_VEL_AMP = np.array([0.1] * 9 + [0.005] * 2 + [0.005] * 6 + [0.005] * 3
                        + [0.1] * 3 + [0.005] * 3 + [0.1] * 3 + [0.005])
D4RL_NOISE_RATIO = 0.1
D4RL_POS_BOUND = np.array([[-2.9, 2.9], [-1.8, 1.8], [-2.9, 2.9], [-3.1, 0.0], [-2.9, 2.9],
                           [0.0, 3.8], [-2.9, 2.9], [0.0, 0.04], [0.0, 0.04]])
D4RL_VEL_BOUND = np.array([[-10.0, 10.0]] * 9)
D4RL_ACT_AMP = 2.0


def name_id(model, kind, name):
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, name
    return i


def model_info(model):
    return {"nq": int(model.nq), "nv": int(model.nv), "nu": int(model.nu),
            "nmocap": int(model.nmocap), "timestep": float(model.opt.timestep),
            "integrator": int(model.opt.integrator),
            "actuator_ctrlrange": model.actuator_ctrlrange.tolist(),
            "actuator_gainprm": model.actuator_gainprm[:, :3].tolist(),
            "actuator_biasprm": model.actuator_biasprm[:, :3].tolist(),
            "iterations": int(model.opt.iterations),
            "noslip_iterations": int(model.opt.noslip_iterations)}


def pen_info(model):
    info = model_info(model)
    info["eps_ball"] = model.site_pos[name_id(model, mujoco.mjtObj.mjOBJ_SITE, "eps_ball")].tolist()
    info["target_pos"] = model.body_pos[name_id(model, mujoco.mjtObj.mjOBJ_BODY, "target")].tolist()
    return info


def kitchen_info(model):
    info = model_info(model)
    found = []
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        if (model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
                and np.allclose(model.geom_size[g][:2], [0.12, 0.9])
                and np.allclose(model.body_pos[body], [0.0, 0.0, 1.8])):
            found.append(g)
    assert len(found) == 1, found
    info["pedestal"] = {"contype": int(model.geom_contype[found[0]]),
                        "conaffinity": int(model.geom_conaffinity[found[0]])}
    info["init_qpos"] = list(KITCHEN_INIT_QPOS)
    return info


def ends(row):
    return row["terminated"] or row["truncated"]


# ---------------------------------------------------------------- pen

def pen_sites(model):
    site = lambda n: name_id(model, mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
    return {"obj": name_id(model, mujoco.mjtObj.mjOBJ_BODY, "Object"),
            "target": name_id(model, mujoco.mjtObj.mjOBJ_BODY, "target"),
            "eps": site("eps_ball"), "obj_t": site("object_top"), "obj_b": site("object_bottom"),
            "tar_t": site("target_top"), "tar_b": site("target_bottom")}


def pen_measures(data, ids, pen_length, tar_length):
    """(observation, distance, orientation similarity, pen height) as the pen env reads them."""
    obj_pos = data.xpos[ids["obj"]].copy()
    desired_pos = data.site_xpos[ids["eps"]].copy()
    obj_orien = (data.site_xpos[ids["obj_t"]] - data.site_xpos[ids["obj_b"]]) / pen_length
    desired_orien = (data.site_xpos[ids["tar_t"]] - data.site_xpos[ids["tar_b"]]) / tar_length
    obs = np.concatenate([data.qpos[:-6], obj_pos, data.qvel[-6:], obj_orien, desired_orien,
                          obj_pos - desired_pos, obj_orien - desired_orien])
    dist = float(np.linalg.norm(obj_pos - desired_pos))
    sim = float(np.dot(obj_orien, desired_orien))
    return obs, dist, sim, float(obj_pos[2])


def pen_reward(dist, sim, height):
    reward = -dist + sim
    if dist < 0.075 and sim > 0.9:
        reward += 10
    if dist < 0.075 and sim > 0.95:
        reward += 50
    if height < 0.075:
        reward -= 5
    return reward


class D4rlPen:
    """D4RL's PenEnvV0 rules over the mujoco bindings."""

    def __init__(self, limit):
        self.model = mujoco.MjModel.from_xml_path(PEN_XML)
        self.data = mujoco.MjData(self.model)
        act = lambda n: name_id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)  # noqa: E731
        wrist = slice(act("A_WRJ1"), act("A_WRJ0") + 1)
        hand = slice(act("A_FFJ3"), act("A_THJ0") + 1)
        self.model.actuator_gainprm[wrist, :3] = np.array([10, 0, 0])
        self.model.actuator_gainprm[hand, :3] = np.array([1, 0, 0])
        self.model.actuator_biasprm[wrist, :3] = np.array([0, -10, 0])
        self.model.actuator_biasprm[hand, :3] = np.array([0, -1, 0])
        self.ids = pen_sites(self.model)
        self.act_mid = np.mean(self.model.actuator_ctrlrange, axis=1)
        self.act_rng = 0.5 * (self.model.actuator_ctrlrange[:, 1] - self.model.actuator_ctrlrange[:, 0])
        self.limit = limit

    def start(self, case):
        m, d, ids = self.model, self.data, self.ids
        mujoco.mj_resetData(m, d)
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        m.body_quat[ids["target"]] = np.array(case["target_quat"], dtype=np.float64)
        mujoco.mj_forward(m, d)
        self.pen_length = np.linalg.norm(d.site_xpos[ids["obj_t"]] - d.site_xpos[ids["obj_b"]])
        self.tar_length = np.linalg.norm(d.site_xpos[ids["tar_t"]] - d.site_xpos[ids["tar_b"]])
        d.qpos[:] = np.array(case["qpos"], dtype=np.float64)
        d.qvel[:] = np.array(case["qvel"], dtype=np.float64)
        mujoco.mj_forward(m, d)
        self.t = 0
        return pen_measures(d, ids, self.pen_length, self.tar_length)[0]

    def step(self, a):
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        self.data.ctrl[:] = self.act_mid + a * self.act_rng
        for _ in range(PEN_FRAME_SKIP):
            mujoco.mj_step(self.model, self.data)
        self.t += 1
        obs, dist, sim, height = pen_measures(self.data, self.ids, self.pen_length, self.tar_length)
        terminated = height < 0.075
        return {"obs": obs.tolist(), "reward": float(pen_reward(dist, sim, height)),
                "terminated": bool(terminated),
                "truncated": bool(not terminated and self.t == self.limit),
                "success": bool(dist < 0.075 and sim > 0.95),
                "qpos": self.data.qpos.tolist(), "qvel": self.data.qvel.tolist()}


def run_pen_d4rl(spec):
    env = D4rlPen(spec["max_episode_steps"])
    out = []
    for case in spec["cases"]:
        start = env.start(case)
        rows = []
        for a in case["actions"]:
            rows.append(env.step(a))
            if ends(rows[-1]):
                break
        out.append({"start_obs": start.tolist(), "rows": rows})
    return pen_info(env.model), out


def run_pen_gym(spec):
    import gymnasium as gym
    import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)
    env = gym.make("AdroitHandPen-v1", max_episode_steps=spec["max_episode_steps"])
    base = env.unwrapped
    out = []
    for case in spec["cases"]:
        env.reset(seed=0)
        base.set_env_state({"qpos": np.array(case["qpos"], dtype=np.float64),
                            "qvel": np.array(case["qvel"], dtype=np.float64),
                            "desired_orien": np.array(case["target_quat"], dtype=np.float64)})
        start = base._get_obs()
        rows = []
        for a in case["actions"]:
            obs, r, term, trunc, info = env.step(np.array(a, dtype=np.float64))
            rows.append({"obs": np.asarray(obs).tolist(), "reward": float(r),
                         "terminated": bool(term), "truncated": bool(trunc),
                         "success": bool(info["success"]),
                         "qpos": base.data.qpos.tolist(), "qvel": base.data.qvel.tolist()})
            if term or trunc:
                break
        out.append({"start_obs": np.asarray(start).tolist(), "rows": rows})
    return pen_info(base.model), out


# ---------------------------------------------------------------- kitchen

class NoiseFeed:
    """Stands in for np_random: hands out one case's U(-1, 1) draws, observation by observation."""

    def __init__(self, draws, per_obs):
        self.draws = [np.asarray(d, dtype=np.float64) for d in draws]
        for k, d in enumerate(self.draws):
            assert d.shape == (per_obs,), "noise[%d] has %s values, want %d" % (k, d.shape, per_obs)
        self.index = -1
        self.used = 0

    def begin(self, k):
        assert self.index == -1, "observation %d still open" % self.index
        assert k < len(self.draws), "no noise for observation %d" % k
        self.index, self.used = k, 0

    def end(self):
        want = len(self.draws[self.index])
        assert self.used == want, "observation %d took %d draws, want %d" % (self.index, self.used, want)
        self.index = -1

    def uniform(self, low=0.0, high=1.0, size=None):
        assert low == -1 and high == 1, (low, high)
        assert self.index >= 0, "a draw outside any observation"
        shape = tuple(np.atleast_1d(size)) if size is not None else ()
        n = int(np.prod(shape)) if shape else 1
        row = self.draws[self.index]
        assert self.used + n <= len(row), "observation %d wants more than its draws" % self.index
        vals = row[self.used:self.used + n].copy()
        self.used += n
        return vals.reshape(shape) if shape else float(vals[0])


def goal_vector(tasks):
    goal = np.zeros(30)
    for t in tasks:
        goal[TASK_QPOS[t]] = TASK_GOAL[t]
    return goal


def d4rl_kitchen_xml():
    """kitchen_env_model_d4rl.xml: the gymnasium-robotics model with a
    non-colliding pedestal, as scripts/setup.sh writes it (the parity test
    checks the pedestal's contact flags from "model")."""
    if not os.path.exists(KITCHEN_D4RL_XML):
        sys.exit(KITCHEN_D4RL_XML + " is missing: run `bash scripts/setup.sh`")
    return KITCHEN_D4RL_XML


class D4rlKitchen:
    """D4RL's KitchenBase / KitchenV0 / Robot_VelAct rules over the mujoco bindings."""

    def __init__(self, tasks, limit):
        self.model = mujoco.MjModel.from_xml_path(d4rl_kitchen_xml())
        self.data = mujoco.MjData(self.model)
        assert self.model.nq == 30 and self.model.nv == 29 and self.model.nu == 9
        self.tasks = list(tasks)
        self.goal = goal_vector(self.tasks)
        self.limit = limit
        self.step_duration = KITCHEN_FRAME_SKIP * self.model.opt.timestep
        self.n_frames = int(self.step_duration / self.model.opt.timestep)

    def observe(self):
        """Robot.get_obs with robot_noise_ratio 0.1, then KitchenV0's goal-concatenated vector."""
        d, u = self.data, self.feed.uniform
        qp = d.qpos[:9].copy()
        qv = d.qvel[:9].copy()
        obj_qp = d.qpos[-21:].copy()
        obj_qv = d.qvel[-21:].copy()
        qp += D4RL_NOISE_RATIO * D4RL_POS_AMP[:9] * u(low=-1.0, high=1.0, size=9)
        qv += D4RL_NOISE_RATIO * D4RL_VEL_AMP[:9] * u(low=-1.0, high=1.0, size=9)
        obj_qp += D4RL_NOISE_RATIO * D4RL_POS_AMP[-21:] * u(low=-1.0, high=1.0, size=21)
        obj_qv += D4RL_NOISE_RATIO * D4RL_VEL_AMP[-21:] * u(low=-1.0, high=1.0, size=21)
        self.last_qp = qp
        self.obj_qp = obj_qp
        return np.concatenate([qp, obj_qp, self.goal])

    def observation(self, k):
        self.feed.begin(k)
        obs = self.observe()
        self.feed.end()
        return obs

    def start(self, case):
        m, d = self.model, self.data
        self.feed = NoiseFeed(case["noise"], 60)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = KITCHEN_INIT_QPOS
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self.remaining = set(self.tasks)
        reset_obs = self.observation(0)
        d.qpos[:] = np.array(case["qpos"], dtype=np.float64)
        d.qvel[:] = np.array(case["qvel"], dtype=np.float64)
        mujoco.mj_forward(m, d)
        self.t = 0
        return reset_obs, self.observation(1)

    def step(self, a):
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        vel = np.clip(a * D4RL_ACT_AMP, D4RL_VEL_BOUND[:, 0], D4RL_VEL_BOUND[:, 1])
        pos = self.last_qp + vel * self.step_duration
        self.data.ctrl[:] = np.clip(pos, D4RL_POS_BOUND[:, 0], D4RL_POS_BOUND[:, 1])
        for _ in range(self.n_frames):
            mujoco.mj_step(self.model, self.data)
        self.t += 1
        obs = self.observation(self.t + 1)
        completed = []
        for task in self.remaining:
            idx = np.array(TASK_QPOS[task])
            if np.linalg.norm(self.obj_qp[idx - 9] - self.goal[idx]) < COMPLETE_BELOW:
                completed.append(task)
        for task in completed:
            self.remaining.remove(task)
        terminated = not self.remaining
        return {"obs": obs.tolist(), "reward": float(len(completed)),
                "terminated": bool(terminated),
                "truncated": bool(not terminated and self.t == self.limit),
                "success": bool(not self.remaining),
                "qpos": self.data.qpos.tolist(), "qvel": self.data.qvel.tolist(),
                "completed": sorted(completed), "remaining": sorted(self.remaining)}


def run_kitchen_d4rl(spec):
    env = D4rlKitchen(spec["tasks"], spec["max_episode_steps"])
    out = []
    for case in spec["cases"]:
        reset_obs, start = env.start(case)
        rows = []
        for a in case["actions"]:
            rows.append(env.step(a))
            if ends(rows[-1]):
                break
        out.append({"reset_obs": reset_obs.tolist(), "start_obs": start.tolist(), "rows": rows})
    return kitchen_info(env.model), out


def patch_joint_helpers():
    """Joint-type tests by int: the shipped helpers test a numpy int against mjtJoint members."""
    from gymnasium_robotics.utils import mujoco_utils

    free, ball = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)

    def joint(model, name):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert j != -1, "Joint with name '%s' is not part of the model!" % name
        kind = int(model.jnt_type[j])
        assert kind in (free, ball, hinge, slide), kind
        return j, kind

    def get_joint_qpos(model, data, name):
        j, kind = joint(model, name)
        n = 7 if kind == free else 4 if kind == ball else 1
        adr = int(model.jnt_qposadr[j])
        return data.qpos[adr:adr + n].copy()

    def get_joint_qvel(model, data, name):
        j, kind = joint(model, name)
        n = 6 if kind == free else 4 if kind == ball else 1
        adr = int(model.jnt_dofadr[j])
        return data.qvel[adr:adr + n].copy()

    originals = (mujoco_utils.get_joint_qpos, mujoco_utils.get_joint_qvel)
    for mod in list(sys.modules.values()):
        if not (getattr(mod, "__name__", None) or "").startswith("gymnasium_robotics"):
            continue
        if getattr(mod, "get_joint_qpos", None) is originals[0]:
            mod.get_joint_qpos = get_joint_qpos
        if getattr(mod, "get_joint_qvel", None) is originals[1]:
            mod.get_joint_qvel = get_joint_qvel


def run_kitchen_gym(spec):
    import gymnasium as gym
    import gymnasium_robotics
    from gymnasium.spaces import flatten
    import gymnasium_robotics.envs.franka_kitchen.franka_env  # noqa: F401 (loaded before patching)
    gym.register_envs(gymnasium_robotics)
    patch_joint_helpers()
    tasks = list(spec["tasks"])
    env = gym.make("FrankaKitchen-v1", tasks_to_complete=tasks,
                   max_episode_steps=spec["max_episode_steps"])
    base = env.unwrapped
    robot = base.robot_env
    space = env.observation_space

    def observed(feed, k, make):
        feed.begin(k)
        obs = make()
        feed.end()
        return obs

    out = []
    for case in spec["cases"]:
        feed = NoiseFeed(case["noise"], 59)
        # reset(seed=None) keeps robot_env's generator, so the feed stays in place for reset.
        robot.np_random = feed
        reset_obs, _ = observed(feed, 0, lambda: env.reset())
        assert robot.np_random is feed
        robot.set_state(np.array(case["qpos"], dtype=np.float64), np.array(case["qvel"], dtype=np.float64))
        start = observed(feed, 1, lambda: base._get_obs(robot._get_obs()))
        rows = []
        done_tasks = set()
        for k, a in enumerate(case["actions"]):
            obs, r, term, trunc, info = observed(feed, k + 2, lambda: env.step(np.array(a, dtype=np.float64)))
            done_tasks.update(info["episode_task_completions"])
            rows.append({"obs": flatten(space, obs).tolist(), "obs_dict": obs["observation"].tolist(),
                         "reward": float(r), "terminated": bool(term), "truncated": bool(trunc),
                         "success": bool(done_tasks >= set(tasks)),
                         "qpos": base.data.qpos.tolist(), "qvel": base.data.qvel.tolist(),
                         "completed": sorted(info["step_task_completions"]),
                         "remaining": sorted(info["tasks_to_complete"])})
            if term or trunc:
                break
        out.append({"reset_obs": flatten(space, reset_obs).tolist(),
                    "start_obs": flatten(space, start).tolist(),
                    "start_obs_dict": start["observation"].tolist(), "rows": rows})
    return kitchen_info(base.model), out


RUNNERS = {("pen", "d4rl"): run_pen_d4rl, ("pen", "gym"): run_pen_gym,
           ("kitchen", "d4rl"): run_kitchen_d4rl, ("kitchen", "gym"): run_kitchen_gym}


def reset_statistics(spec):
    """The real environments' resets, seeds 0 .. n - 1: the pen's target
    orientation (observation entries 36-38) and quaternion, the kitchen's
    qpos and qvel after reset."""
    import gymnasium as gym
    import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)
    n = spec["reset_statistics"]
    if spec["task"] == "pen":
        env = gym.make("AdroitHandPen-v1")
        base = env.unwrapped
        target = base.model.body("target").id
        orien, quats = [], []
        for seed in range(n):
            obs, _ = env.reset(seed=seed)
            orien.append(np.asarray(obs[36:39]).tolist())
            quats.append(base.model.body_quat[target].tolist())
        return {"desired_orien": orien, "target_quat": quats}
    patch_joint_helpers()
    env = gym.make("FrankaKitchen-v1", tasks_to_complete=list(spec["tasks"]))
    base = env.unwrapped
    qpos, qvel = [], []
    for seed in range(n):
        env.reset(seed=seed)
        qpos.append(base.data.qpos.tolist())
        qvel.append(base.data.qvel.tolist())
    return {"qpos": qpos, "qvel": qvel}


def main():
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    if "reset_statistics" in spec:
        with open(sys.argv[2], "w") as f:
            json.dump(reset_statistics(spec), f)
        return
    model, cases = RUNNERS[(spec["task"], spec["flavour"])](spec)
    with open(sys.argv[2], "w") as f:
        json.dump({"model": model, "cases": cases}, f)


if __name__ == "__main__":
    main()
