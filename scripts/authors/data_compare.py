"""The authors' data pipeline and dac's Q-learning view of one D4RL-layout
file, array by array.

    .venv-authors/bin/python scripts/authors/data_compare.py AUTHORS_CHECKOUT FILE.hdf5 [--json]

Their path, run as their main.py runs it for locomotion (reward_tune
iql_locomotion): D4RL's own `qlearning_dataset` (from the d4rl 1.1 wheel
that scripts/setup.sh downloads into .deps/wheels: the file's arrays in,
the rows D4RL keeps out), their `D4RLDataset` (actions clipped to
1 - 1e-5, trajectory ends where the next row is not the next state, at a
terminal, and at the last row; masks = 1 - terminal) and their
`traj_return_normalize(dataset, 1000)` applied to the rewards. gym, ray
and their environment wrappers are stood in for by empty modules: only
the data code runs.

dac's: `examples/qlearning_view` (the view `dac train` trains on, with
`--reward-shaping iql-locomotion`).

Prints, per array, the rows on each side and the largest difference, the
trajectory returns' extremes and the reward scale on each side. Exit status
0 when the rows kept are the same and every array agrees to f32 rounding.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import types
import zipfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


class _Anything(types.ModuleType):
    """A stand-in module: every attribute is an empty class."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        cls = type(name, (), {"__init__": lambda self, *a, **k: None})
        setattr(self, name, cls)
        return cls


def stub(*names):
    for n in names:
        m = _Anything(n)
        m.__path__ = []
        sys.modules[n] = m


def their_dataset(checkout, path):
    """Their `D4RLDataset` of `path` (scanning batches, as main.py makes it)
    and their iql_locomotion reward function for it."""
    import h5py

    # D4RL 1.1's data functions, out of the wheel; its environments are not needed.
    wheel = os.path.join(REPO, ".deps", "wheels", "d4rl-1.1-py3-none-any.whl")
    if not os.path.isfile(wheel):
        sys.exit(f"error: {wheel} is missing: run scripts/setup.sh")
    d4rl_dir = tempfile.mkdtemp(prefix="d4rl-")
    with zipfile.ZipFile(wheel) as z:
        for member in ("d4rl/__init__.py", "d4rl/offline_env.py", "d4rl/infos.py"):
            z.extract(member, d4rl_dir)
    os.environ["D4RL_SUPPRESS_IMPORT_ERROR"] = "1"
    stub("gym", "gym.utils", "gym.wrappers", "gym.wrappers.pixel_observation", "ray", "wrappers")
    sys.modules["gym"].utils = sys.modules["gym.utils"]
    sys.modules["gym"].wrappers = sys.modules["gym.wrappers"]
    sys.modules["gym.utils"].colorize = lambda s, *a, **k: s
    sys.path.insert(0, d4rl_dir)
    sys.path.insert(1, checkout)
    # Their `datasets/__init__.py` builds environments; load its modules alone.
    pkg = types.ModuleType("datasets")
    pkg.__path__ = [os.path.join(checkout, "datasets")]
    sys.modules["datasets"] = pkg
    from datasets.d4rl_dataset import D4RLDataset
    from utils import traj_return_normalize

    with h5py.File(path, "r") as f:
        data = {k: np.asarray(f[k]) for k in ("observations", "actions", "rewards", "terminals", "timeouts") if k in f}

    class FileEnv:
        def get_dataset(self, **kwargs):
            return dict(data)

    ds = D4RLDataset(FileEnv(), scanning=True)
    return ds, traj_return_normalize(ds, scale=1000.0)


def their_view(checkout, path):
    ds, tune = their_dataset(checkout, path)
    from datasets.dataset import split_into_trajectories

    # Every trajectory's return as traj_return_normalize sums it (its
    # `returns` list leaves out the last trajectory; the scale uses them all).
    trajs, _ = split_into_trajectories(ds.observations, ds.actions, ds.rewards, ds.masks,
                                       ds.dones_float, ds.next_observations)
    returns = [sum(step[2] for step in traj) for traj in trajs]
    return dict(
        observations=ds.observations,
        actions=ds.actions,
        rewards=np.asarray(tune(ds.rewards), np.float32),
        next_observations=ds.next_observations,
        masks=ds.masks,
    ), np.asarray(returns, np.float64)


def dac_view(path):
    from safetensors.numpy import load_file
    from safetensors import safe_open

    exe = os.path.join(REPO, "target", "release", "examples", "qlearning_view")
    if not os.path.exists(exe):
        subprocess.run(["cargo", "build", "--release", "--example", "qlearning_view"], cwd=REPO, check=True)
    out = os.path.join(tempfile.mkdtemp(prefix="dac-view-"), "view.safetensors")
    subprocess.run([exe, path, out, "iql-locomotion"], check=True)
    arrays = load_file(out)
    with safe_open(out, "np") as f:
        returns = np.asarray(json.loads(f.metadata()["trajectory_returns"]), np.float64)
    return arrays, returns


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkout")
    ap.add_argument("file")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    theirs, their_returns = their_view(args.checkout, args.file)
    ours, our_returns = dac_view(args.file)
    report = {"file": args.file, "rows": {"authors": int(len(theirs["rewards"])), "dac": int(len(ours["rewards"]))}}
    same_rows = report["rows"]["authors"] == report["rows"]["dac"]
    ok = same_rows
    diffs = {}
    if same_rows:
        for k, v in theirs.items():
            a = np.asarray(v, np.float64).reshape(len(v), -1)
            b = np.asarray(ours[k], np.float64).reshape(len(v), -1)
            d = float(np.abs(a - b).max()) if a.size else 0.0
            scale = float(np.abs(a).max()) if a.size else 0.0
            diffs[k] = {"max_abs": d, "max_rel": d / max(scale, 1e-30)}
            ok &= d <= 1e-6 * max(scale, 1.0)
    report["arrays"] = diffs
    gap = lambda r: float(r.max() - r.min())
    report["trajectories"] = {"authors": int(len(their_returns)), "dac": int(len(our_returns))}
    report["return_gap"] = {"authors": gap(their_returns), "dac": gap(our_returns)}
    report["reward_scale"] = {s: 1000.0 / g for s, g in report["return_gap"].items()}
    ok &= len(their_returns) == len(our_returns)
    # Their returns are float32 sums, dac's float64.
    ok &= abs(report["return_gap"]["authors"] - report["return_gap"]["dac"]) <= 1e-5 * report["return_gap"]["dac"]
    report["agree"] = bool(ok)
    if not args.json:
        print(f"{args.file}: rows kept, authors {report['rows']['authors']}, dac {report['rows']['dac']}")
        for k, d in diffs.items():
            print(f"  {k}: max |difference| {d['max_abs']:.3g} (relative {d['max_rel']:.2g})")
        print(f"  trajectories: {report['trajectories']['authors']} / {report['trajectories']['dac']}; "
              f"max - min return {report['return_gap']['authors']:.6f} / {report['return_gap']['dac']:.6f}; "
              f"reward scale {report['reward_scale']['authors']:.8f} / {report['reward_scale']['dac']:.8f}")
    print(json.dumps(report))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
