"""The equal-steps table of BENCHMARKS.md from the runs' logs: per step,
each quantity's value for every seed of the authors' learner and of dac,
dac's mean and range, and where the authors' seeds fall against it.

    python3 scripts/authors/equal_steps_table.py --authors a-s0.jsonl a-s1.jsonl ... \
        --dac RUN_s0 RUN_s1 ... [--steps 1000,3000,6000,10000] [--keys q_mean,critic_loss,q_std]

`--authors` are `equal_steps.py` logs (one JSON line per 100 steps),
`--dac` run folders of `dac train --log-every 100` (their metrics.csv, and
eval.csv for the evaluations). Both are window means over the same 100
steps. Prints Markdown: one table per quantity, then one line per seed
with the last evaluation (dac's eval.csv; the authors' from
`evaluate.py` JSON lines given by `--authors-eval`). Standard library only.
"""

import argparse
import csv
import json
import os


def authors_rows(path):
    rows = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith("{"):
                r = json.loads(line)
                rows[int(r["step"])] = r
    return rows


def dac_rows(run):
    rows = {}
    with open(os.path.join(run, "metrics.csv")) as f:
        for r in csv.DictReader(f):
            rows[int(r["step"])] = {k: float(v) for k, v in r.items() if v != ""}
    return rows


def dac_seed(run):
    with open(os.path.join(run, "config.toml")) as f:
        for line in f:
            if line.startswith("seed = "):
                return int(line.split("=")[1])
    return None


def dac_last_eval(run):
    p = os.path.join(run, "eval.csv")
    if not os.path.exists(p):
        return None
    with open(p) as f:
        rows = list(csv.DictReader(f))
    return rows[-1] if rows else None


def fmt(x):
    if x is None:
        return "-"
    a = abs(x)
    return f"{x:.1f}" if a >= 100 else f"{x:.2f}" if a >= 1 else f"{x:.3f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--authors", nargs="+", required=True)
    ap.add_argument("--dac", nargs="+", required=True)
    ap.add_argument("--authors-eval", nargs="*", default=[])
    ap.add_argument("--steps", default="1000,3000,6000,8000,10000")
    ap.add_argument("--keys", default="q_mean,critic_loss,q_std,bc_loss,eta,q_norm")
    args = ap.parse_args()
    steps = [int(s) for s in args.steps.split(",")]
    theirs = [authors_rows(p) for p in args.authors]
    ours = [dac_rows(r) for r in args.dac]
    a_seeds = [next(iter(t.values()))["seed"] if t else "?" for t in theirs]
    d_seeds = [dac_seed(r) for r in args.dac]
    for key in args.keys.split(","):
        print(f"\n{key}:\n")
        print("| step | authors (" + ", ".join(f"s{i}" for i in a_seeds) + ") | dac ("
              + ", ".join(f"s{i}" for i in d_seeds) + ") | dac mean, range | authors against the dac mean |")
        print("|---|---|---|---|---|")
        for s in steps:
            a = [t.get(s, {}).get(key) for t in theirs]
            d = [o.get(s, {}).get(key) for o in ours]
            dv = [x for x in d if x is not None]
            if dv:
                mean = sum(dv) / len(dv)
                rng = (max(dv) - min(dv)) / abs(mean) * 100 if mean else 0.0
                vs = ", ".join("-" if x is None else f"{(x - mean) / abs(mean) * 100:+.1f}%" for x in a)
                inside = sum(1 for x in a if x is not None and min(dv) <= x <= max(dv))
                summary = f"{fmt(mean)}, {rng:.1f}%"
                vs = f"{vs} ({inside} of {sum(x is not None for x in a)} inside)"
            else:
                summary, vs = "-", "-"
            print(f"| {s:,} | {' / '.join(fmt(x) for x in a)} | {' / '.join(fmt(x) for x in d)} | {summary} | {vs} |")
    print("\nevaluations (the last one of each run):\n")
    for run in args.dac:
        e = dac_last_eval(run)
        if e:
            print(f"- dac s{dac_seed(run)}: step {e['step']}, normalised "
                  f"{float(e['normalized_score']):.1f} (mean return {float(e['mean_return']):.1f})")
    for p in args.authors_eval:
        with open(p) as f:
            for line in f:
                if line.startswith("{"):
                    e = json.loads(line)
                    print(f"- authors s{e['seed']}: step {e['step']}, normalised {e['normalized_score']:.1f} "
                          f"(mean return {e['mean_return']:.1f}, {e['episodes']} episodes, {e['env']})")


if __name__ == "__main__":
    main()
