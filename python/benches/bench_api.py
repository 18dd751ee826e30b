"""The Python API's overhead, measured beside the CLI in one sitting.

    .venv/bin/python python/benches/bench_api.py [--rounds 2] [--steps 150]

- `fit` against `dac train`: the same dataset (Hopper-v4 random-policy
  rows), the official settings, the same steps and threads, alternating;
  updates/s from each run's summary.json.
- `predict` on one state against the Rust acting time of `dac-bench
  --preset hopper` (a frozen policy made once, then one-state calls).
Prints one JSON line per measurement and a summary.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import dac  # noqa: E402
from conftest import ROOT, rollouts  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--steps", type=int, default=150)
    a = p.parse_args()
    import h5py

    work = Path(tempfile.mkdtemp(prefix="dac-bench-api-"))
    data = work / "hopper-medium-v2.hdf5"
    with h5py.File(data, "w") as f:
        for k, v in rollouts(20_000).items():
            f.create_dataset(k, data=v)
    dac_bin = ROOT / "target" / "release" / "dac"
    res = {"cli": [], "python": []}
    def cli(r):
        out = work / f"cli-{r}"
        subprocess.run([str(dac_bin), "train", "--dataset", str(data), "--steps", str(a.steps), "--eval-every",
                        str(a.steps), "--eval-episodes", "1", "--threads", "2", "--out", str(out)],
                       check=True, capture_output=True)
        res["cli"].append(json.loads((out / "summary.json").read_text())["updates_per_s"])

    def python(r):
        out = work / f"py-{r}"
        dac.DAC(threads=2).fit(dac.Dataset.from_file(data), a.steps, eval_every=a.steps, eval_episodes=1,
                              log_dir=out)
        res["python"].append(json.loads((out / "summary.json").read_text())["updates_per_s"])

    # ABBA order (CLI first in even rounds, Python first in odd ones), so a
    # machine that drifts within a round favours neither.
    for r in range(a.rounds):
        for run in ((cli, python) if r % 2 == 0 else (python, cli)):
            run(r)
        print(json.dumps({"round": r + 1, "cli_updates_per_s": res["cli"][-1],
                          "python_updates_per_s": res["python"][-1]}))
    m = dac.DAC.load(work / "py-0")
    one = rollouts(1, seed=9)["observations"]
    for _ in range(5):
        m.predict(one)
    lat = []
    for _ in range(200):
        t = time.perf_counter()
        m.predict(one)
        lat.append((time.perf_counter() - t) * 1e3)
    bench = subprocess.run([str(ROOT / "target" / "release" / "dac-bench"), "--preset", "hopper", "--seconds", "3",
                            "--threads", "2", "--json", str(work / "bench.json")], check=True, capture_output=True)
    rust = json.loads((work / "bench.json").read_text())["act_ms"]
    print(json.dumps({"predict_one_state_ms": {"median": float(np.median(lat)), "p10": float(np.percentile(lat, 10)),
                                               "p90": float(np.percentile(lat, 90))},
                      "rust_act_one_state_ms": rust}))
    ratios = [p / c for p, c in zip(res["python"], res["cli"])]
    print(f"fit / dac train updates/s per round: {', '.join(f'{x:.3f}' for x in ratios)}; "
          f"predict {np.median(lat) * 1e3:.0f} us vs Rust acting {rust['median'] * 1e3:.0f} us "
          f"(difference {(np.median(lat) - rust['median']) * 1e3:+.0f} us)")


if __name__ == "__main__":
    main()
