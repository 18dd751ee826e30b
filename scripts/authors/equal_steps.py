"""The authors' learner trained on a D4RL-layout file as their main.py
trains it, for an equal-steps comparison with `dac train`.

    .venv-authors/bin/python scripts/authors/equal_steps.py AUTHORS_CHECKOUT FILE.hdf5 \
        [--steps 10000] [--seed 0] [--preset hopper-medium] [--log-every 100] \
        [--checkpoint authors-s0.ckpt [--checkpoint-every 500]] >> authors-s0.jsonl

Their data path (scripts/authors/data_compare.py: D4RL's qlearning_dataset,
their D4RLDataset with scanning batches, iql_locomotion rewards applied to
the dataset as main.py does), their DACLearner with the preset's settings
(scripts/authors/step_compare.py) and the cosine horizon equal to --steps,
as main.py sets `lr_decay_steps = max_steps` (and as `dac train --steps`
does). numpy's global generator, which their batches use, is seeded with
--seed, as is the learner.

Prints one JSON line every --log-every steps: the means over those steps
of their logged quantities (critic loss, mean Q, ensemble std of Q, bc
loss, guidance loss, eta, q_norm, mean |guidance gradient|), the window
dac's metrics.csv averages over with the same --log-every. No evaluation
(their evaluation needs gym's MuJoCo environments).

With --checkpoint PATH the run can be stopped and continued: every
--checkpoint-every steps (a multiple of --log-every) the learner's state
(parameters, Adam states, target networks, eta, JAX key, step counter),
the dataset's scanning order and position and numpy's global generator
are written to PATH atomically (PATH.tmp, then a rename). Started again
with the same arguments and an existing PATH, the run continues from the
saved step and prints only the rows after it, so appending to the same
log gives the log of an uninterrupted run (the learner is a pure function
of those states: the rows agree to the last printed digit, wall_s
restarting from the resumed step's value). The last step is saved too,
so the trained learner can be evaluated afterwards.
"""

import argparse
import json
import os
import pickle
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_update import load_learner  # noqa: E402
from data_compare import their_dataset  # noqa: E402
from step_compare import PRESETS  # noqa: E402

# Their info keys and dac's metrics.csv names.
NAMES = {"critic_loss": "critic_loss", "qs": "q_mean", "qs_std": "q_std", "bc_loss": "bc_loss",
         "guidance_loss": "guidance_loss", "eta": "eta", "Q_norm": "q_norm", "Q_grad_abs": "grad_abs_mean"}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkout")
    ap.add_argument("file")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="hopper-medium", choices=sorted(PRESETS))
    ap.add_argument("--log-every", type=int, default=100)
    ap.add_argument("--checkpoint", help="file to save the run's state to and continue it from")
    ap.add_argument("--checkpoint-every", type=int, default=500)
    args = ap.parse_args()
    if args.checkpoint and args.checkpoint_every % args.log_every:
        ap.error("--checkpoint-every must be a multiple of --log-every")
    learner, ds = build_learner(args)
    start, wall0 = 0, 0.0
    if args.checkpoint and os.path.exists(args.checkpoint):
        start, wall0 = restore(args.checkpoint, learner, ds, args)
        print(f"continuing from step {start} of {args.checkpoint}", file=sys.stderr, flush=True)
    window = {k: [] for k in NAMES}
    t0 = time.time() - wall0
    if start >= args.steps:
        print(f"{args.checkpoint} is at step {start}: the run is complete", file=sys.stderr)
        return
    for i in range(start + 1, args.steps + 1):
        info = learner.update(ds.sample(256))
        for k in NAMES:
            window[k].append(info[k])
        if i % args.log_every == 0:
            row = {"step": i, "seed": args.seed, "wall_s": round(time.time() - t0, 1)}
            row.update({NAMES[k]: float(np.mean([float(v) for v in vs])) for k, vs in window.items()})
            print(json.dumps(row), flush=True)
            window = {k: [] for k in NAMES}
        if args.checkpoint and (i % args.checkpoint_every == 0 or i == args.steps):
            save(args.checkpoint, learner, ds, args, i, time.time() - t0)


def build_learner(args):
    """Their dataset of `args.file` (rewards shaped, numpy seeded with
    `args.seed` first, as their main.py does) and their learner with the
    preset's settings: the state of a fresh run."""
    import jax

    jax.config.update("jax_platforms", "cpu")
    np.random.seed(args.seed)
    ds, tune = their_dataset(args.checkout, args.file)
    ds.rewards = tune(ds.rewards)
    DACLearner, _ = load_learner(args.checkout)
    learner = DACLearner(
        ds.observations[:1], ds.actions[:1], seed=args.seed, lr_decay_steps=args.steps,
        num_qs=10, num_q_samples=10, num_action_samples=10, T=5, Q_guidance="soft", q_tar="lcb",
        actor_lr=3e-4, critic_lr=3e-4, hidden_dims=(256, 256, 256), clip_grad_norm=1.0, discount=0.99,
        ema_tau=0.005, update_ema_every=5, step_start_ema=1000, **PRESETS[args.preset],
    )
    return learner, ds


# The learner's attributes that its update changes; the rest is fixed by
# its constructor's arguments.
STATE = ("actor", "actor_tar", "critic", "critic_tar", "eta", "rng", "_n_training_steps")


def save(path, learner, ds, args, step, wall):
    import jax

    state = {
        "args": [args.file, args.seed, args.preset, args.steps, args.log_every],
        "step": step,
        "wall_s": wall,
        "learner": {k: [np.asarray(x) for x in jax.tree_util.tree_leaves(getattr(learner, k))] for k in STATE},
        "scanning_indices": ds.scanning_indices.copy(),
        "batch_idx": ds.batch_idx,
        "numpy": np.random.get_state(),
    }
    with open(path + ".tmp", "wb") as f:
        pickle.dump(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(path + ".tmp", path)


def restore(path, learner, ds, args):
    import jax
    import jax.numpy as jnp

    with open(path, "rb") as f:
        state = pickle.load(f)
    want = [args.file, args.seed, args.preset, args.steps, args.log_every]
    if state["args"] != want:
        sys.exit(f"error: {path} was saved by a run with (file, seed, preset, steps, log_every) = "
                 f"{state['args']}, not {want}")
    for k in STATE:
        value = getattr(learner, k)
        leaves, treedef = jax.tree_util.tree_flatten(value)
        saved = state["learner"][k]
        if len(saved) != len(leaves):
            sys.exit(f"error: {path}: {k} has {len(saved)} arrays, the learner {len(leaves)}")
        restored = [jnp.asarray(x) if isinstance(l, jax.Array) else type(l)(x) for l, x in zip(leaves, saved)]
        setattr(learner, k, jax.tree_util.tree_unflatten(treedef, restored))
    ds.scanning_indices = state["scanning_indices"]
    ds.batch_idx = state["batch_idx"]
    np.random.set_state(state["numpy"])
    return state["step"], state["wall_s"]


if __name__ == "__main__":
    main()
