"""The authors' learner trained on a D4RL-layout file as their main.py
trains it, for an equal-steps comparison with `dac train`.

    .venv-authors/bin/python scripts/authors/equal_steps.py AUTHORS_CHECKOUT FILE.hdf5 \
        [--steps 10000] [--seed 0] [--preset hopper-medium] [--log-every 100] > authors-s0.jsonl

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
"""

import argparse
import json
import os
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
    args = ap.parse_args()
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
    window = {k: [] for k in NAMES}
    t0 = time.time()
    for i in range(1, args.steps + 1):
        info = learner.update(ds.sample(256))
        for k in NAMES:
            window[k].append(info[k])
        if i % args.log_every == 0:
            row = {"step": i, "seed": args.seed, "wall_s": round(time.time() - t0, 1)}
            row.update({NAMES[k]: float(np.mean([float(v) for v in vs])) for k, vs in window.items()})
            print(json.dumps(row), flush=True)
            window = {k: [] for k in NAMES}


if __name__ == "__main__":
    main()
