"""Independent Python reference for the data tests (run by tests/data_parity.rs).

Modes:
  reference IN OUT SHAPING    read a D4RL-layout file with h5py, check its
                              dtypes, and write the Q-learning view to OUT
  reference-minari IN OUT SHAPING   the same for a Minari main_data.hdf5
  write-d4rl OUT SEED         write a D4RL-layout file the way D4RL does
  write-minari OUT SEED       write a Minari-layout file
  compare A B                 exit 1 unless two D4RL files hold equal arrays
  info IN                     print what `dac dataset info --json` should
                              print for IN (D4RL or Minari), as JSON

The view follows D4RL's qlearning_dataset (terminate_on_end=False), then
the IQL/jaxrl post-processing: actions clipped to 1 - 1e-5, trajectory ends
where ||obs[k+1] - next_obs[k]|| > 1e-6 or terminal, and reward shaping.
"""

import json
import sys

import h5py
import numpy as np


def fail(msg):
    print(f"data_reference.py: {msg}", file=sys.stderr)
    sys.exit(1)


def check_d4rl_dtypes(f):
    for k in ["observations", "actions", "rewards", "next_observations"]:
        if k in f and f[k].dtype != np.float32:
            fail(f"{k} has dtype {f[k].dtype}, expected float32")
    for k in ["terminals", "timeouts"]:
        if f[k].dtype != np.bool_:
            fail(f"{k} has dtype {f[k].dtype}, expected bool")
    for k in ["observations", "actions", "rewards", "terminals", "timeouts"]:
        if f[k].compression != "gzip":
            fail(f"{k} is not gzip-compressed ({f[k].compression})")
    if f["rewards"].ndim != 1 or f["terminals"].ndim != 1:
        fail("rewards/terminals are not 1-D")


def qlearning_view(obs, act, rew, term, tout, next_stored=None):
    """D4RL qlearning_dataset: s' = obs[i+1] unless next_stored is given."""
    n = rew.shape[0]
    o, a, r, no, d = [], [], [], [], []
    last = n if next_stored is not None else n - 1
    for i in range(last):
        if tout[i]:
            continue
        o.append(obs[i])
        no.append(next_stored[i] if next_stored is not None else obs[i + 1])
        a.append(act[i])
        r.append(rew[i])
        d.append(bool(term[i]))
    return (np.array(o, np.float32), np.array(a, np.float32), np.array(r, np.float32),
            np.array(no, np.float32), np.array(d, np.bool_))


def postprocess(o, a, r, no, d, shaping):
    lim = 1 - 1e-5
    a = np.clip(a, -lim, lim)
    ends = np.zeros(len(r), np.bool_)
    for k in range(len(r) - 1):
        ends[k] = np.linalg.norm(o[k + 1] - no[k]) > 1e-6 or d[k]
    ends[-1] = True
    returns, acc = [], 0.0
    for k in range(len(r)):
        acc += float(r[k])
        if ends[k]:
            returns.append(acc)
            acc = 0.0
    returns = np.array(returns)
    r = r.astype(np.float32)
    if shaping == "iql_locomotion":
        r = r * np.float32(1000.0 / (returns.max() - returns.min()))
    elif shaping == "antmaze_minus_one":
        r = r - np.float32(1)
    elif shaping == "antmaze_scaled":
        r = (r - np.float32(0.5)) * np.float32(4)
    elif shaping == "antmaze_minus_quarter":
        r = (r - np.float32(0.25)) * np.float32(2)
    elif shaping == "antmaze_x100":
        r = r * np.float32(100)
    elif shaping != "none":
        fail(f"unknown shaping {shaping}")
    masks = 1.0 - d.astype(np.float32)
    return a, r, masks, ends, returns


def write_view(out, o, a, r, no, masks, ends, returns, extra=None):
    with h5py.File(out, "w") as g:
        g["observations"] = o
        g["actions"] = a
        g["rewards"] = r
        g["next_observations"] = no
        g["masks"] = masks
        g["ends"] = ends
        g["returns"] = returns
        for k, v in (extra or {}).items():
            g[k] = v


def reference(path, out, shaping):
    with h5py.File(path, "r") as f:
        check_d4rl_dtypes(f)
        obs, act = f["observations"][:], f["actions"][:]
        rew, term, tout = f["rewards"][:], f["terminals"][:], f["timeouts"][:]
        extra = {}
        if "metadata/seed" in f:  # the file written by data_parity.rs
            for k in ["infos/qpos", "infos/qvel"]:
                if f[k].dtype != np.float32:
                    fail(f"{k} has dtype {f[k].dtype}")
                extra[k.replace("/", "_")] = f[k][:]
            extra["metadata_algorithm"] = f["metadata/algorithm"][()].decode()
            extra["metadata_seed"] = f["metadata/seed"][()]
    o, a, r, no, d = qlearning_view(obs, act, rew, term, tout)
    a, r, masks, ends, returns = postprocess(o, a, r, no, d, shaping)
    write_view(out, o, a, r, no, masks, ends, returns, extra)


def reference_minari(path, out, shaping):
    with h5py.File(path, "r") as f:
        eps = sorted((int(k.split("_")[1]), k) for k in f if k.startswith("episode_"))
        parts = {k: [] for k in ["obs", "next", "act", "rew", "term", "tout"]}
        for _, k in eps:
            e = f[k]
            ob = e["observations"]
            if isinstance(ob, h5py.Group):
                ob = np.concatenate([ob["achieved_goal"][:], ob["observation"][:]], axis=1)
            else:
                ob = ob[:]
            parts["obs"].append(ob[:-1])
            parts["next"].append(ob[1:])
            parts["act"].append(e["actions"][:])
            parts["rew"].append(e["rewards"][:])
            parts["term"].append(e["terminations"][:])
            parts["tout"].append(e["truncations"][:])
    c = {k: np.concatenate(v) for k, v in parts.items()}
    o, a, r, no, d = qlearning_view(c["obs"], c["act"], c["rew"], c["term"], c["tout"], c["next"])
    a, r, masks, ends, returns = postprocess(o, a, r, no, d, shaping)
    write_view(out, o, a, r, no, masks, ends, returns)


def episodes(rng, n_eps, obs_dim, act_dim):
    """Random episodes of varied length ending by terminal, timeout or neither."""
    for e in range(n_eps):
        t = int(rng.integers(3, 12))
        obs = rng.normal(size=(t + 1, obs_dim)).astype(np.float32)
        # up to 1e-3 beyond [-1, 1] is accepted (and clipped) by dac
        act = np.clip(1.2 * rng.uniform(-1, 1, size=(t, act_dim)), -1.0008, 1.0008).astype(np.float32)
        rew = rng.normal(loc=e, size=t).astype(np.float32)
        term = np.zeros(t, np.bool_)
        tout = np.zeros(t, np.bool_)
        kind = e % 3
        if kind == 0:
            term[-1] = True
        elif kind == 1:
            tout[-1] = True
        yield obs, act, rew, term, tout


def write_d4rl(out, seed):
    rng = np.random.default_rng(int(seed))
    cols = {k: [] for k in ["obs", "next", "act", "rew", "term", "tout"]}
    for obs, act, rew, term, tout in episodes(rng, 9, 5, 2):
        cols["obs"].append(obs[:-1])
        cols["next"].append(obs[1:])
        cols["act"].append(act)
        cols["rew"].append(rew)
        cols["term"].append(term)
        cols["tout"].append(tout)
    c = {k: np.concatenate(v) for k, v in cols.items()}
    with h5py.File(out, "w") as f:
        kw = dict(compression="gzip")
        f.create_dataset("observations", data=c["obs"], **kw)
        f.create_dataset("next_observations", data=c["next"], **kw)
        f.create_dataset("actions", data=c["act"], **kw)
        f.create_dataset("rewards", data=c["rew"], **kw)
        f.create_dataset("terminals", data=c["term"], **kw)
        f.create_dataset("timeouts", data=c["tout"], **kw)
        f.create_dataset("infos/qpos", data=rng.normal(size=(len(c["rew"]), 3)).astype(np.float32), **kw)
        f["metadata/algorithm"] = "random"


def write_minari(out, seed):
    rng = np.random.default_rng(int(seed))
    with h5py.File(out, "w") as f:
        # ids out of lexical order on purpose: episode_10 comes after episode_9
        for e, (obs, act, rew, term, tout) in enumerate(episodes(rng, 11, 4, 3)):
            g = f.create_group(f"episode_{e}")
            g.attrs["id"] = e
            g.attrs["total_steps"] = len(rew)
            g["observations"] = obs
            g["actions"] = act
            g["rewards"] = rew.astype(np.float64)
            g["terminations"] = term
            g["truncations"] = tout


def compare(a, b):
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for k in ["observations", "actions", "rewards", "terminals", "timeouts", "next_observations"]:
            if (k in fa) != (k in fb):
                fail(f"{k} present in only one file")
            if k in fa and not np.array_equal(fa[k][:], fb[k][:]):
                fail(f"{k} differs")
            if k in fa and fa[k].dtype != fb[k].dtype:
                fail(f"{k} dtype {fa[k].dtype} vs {fb[k].dtype}")


def info(path):
    with h5py.File(path, "r") as f:
        if "observations" not in f and any(k.startswith("episode_") for k in f):
            fmt = "minari"
            eps = sorted((int(k.split("_")[1]), k) for k in f if k.startswith("episode_"))
            cols = {k: [] for k in ["obs", "next", "act", "rew", "term", "tout"]}
            for _, k in eps:
                e = f[k]
                ob = e["observations"][:]
                cols["obs"].append(ob[:-1])
                cols["next"].append(ob[1:])
                cols["act"].append(e["actions"][:])
                cols["rew"].append(e["rewards"][:])
                cols["term"].append(e["terminations"][:])
                cols["tout"].append(e["truncations"][:])
            c = {k: np.concatenate(v) for k, v in cols.items()}
            obs, nxt, act, rew, term, tout = (c[k] for k in ["obs", "next", "act", "rew", "term", "tout"])
        else:
            fmt = "d4rl"
            obs, act = f["observations"][:], f["actions"][:]
            rew, term, tout = f["rewards"][:], f["terminals"][:], f["timeouts"][:]
            nxt = None
    view = qlearning_view(obs, act, rew, term, tout, nxt)
    returns, acc = [], 0.0
    for i in range(len(rew)):
        acc += float(rew[i])
        if term[i] or tout[i]:
            returns.append(acc)
            acc = 0.0
    out = {
        "format": fmt,
        "rows": int(len(rew)),
        "transitions": int(len(view[2])),
        "episodes": len(returns),
        "obs_dim": int(obs.shape[1]),
        "act_dim": int(act.shape[1]),
        "terminals": int(np.sum(term)),
        "timeouts": int(np.sum(tout)),
        "return": {"min": min(returns), "mean": float(np.mean(returns)), "max": max(returns)}
        if returns else None,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    mode, args = sys.argv[1], sys.argv[2:]
    {"reference": reference, "reference-minari": reference_minari, "write-d4rl": write_d4rl,
     "write-minari": write_minari, "compare": compare, "info": info}[mode](*args)
