"""The authors' DAC learner and dac's, stepped together from the same
parameters, on the same batches with the same random draws.

    .venv-authors/bin/python scripts/authors/step_compare.py AUTHORS_CHECKOUT \
        [--steps 20] [--dataset FILE.hdf5] [--preset hopper-medium] [--horizon 2000000] \
        [--ema-start 1000] [--params-at 1,10] [--out DIR] [--json]

AUTHORS_CHECKOUT is a checkout of github.com/Fang-Lin93/DAC (read at commit
e254357; not fetched here). `.venv-authors` is the speed driver's venv
(scripts/authors/side_by_side.sh makes it: jax/jaxlib 0.10.2, flax 0.12.8,
optax 0.2.9) plus safetensors and h5py.

What it does:
1. Builds their `DACLearner` as their main.py builds it for the preset
   (hopper-medium: rho 1.5, eta 1, eta_lr 0.001, bc_threshold 1, 10 critic
   heads, 10 Q samples, T 5, soft guidance, LCB target), with the cosine
   horizon `--horizon` (dac's `total_steps`, given the same) and the
   target actor's start `--ema-start` (their `step_start_ema`, dac's
   `actor_ema_start`: after that many steps, every 5th step moves the
   target actor). Below 1000 it tests that path in a short run.
2. Runs `--steps` of their (jitted) updates, recording every
   `jax.random.normal` and `jax.random.randint` they draw (an ordered
   `jax.debug.callback` per draw, so the order is the draws'): per step
   the target sampler's start noise and its T per-step noises (their rows
   b N + n), then the actor's t and eps. Batches are rows of `--dataset`
   (a D4RL-layout file: s, a, r, s' = the next row, mask = 1 - terminal;
   rows whose next row starts a new episode are never drawn) or, without
   one, standard-normal states with uniform actions; a numpy generator
   seeded 0 picks them, the same for both learners.
3. Writes a trace (safetensors): their initial actor, critic and targets
   under dac's checkpoint names (flax kernels are in x out, as dac's), and
   per step the batch and the draws in dac's layout (target rows k B + i).
4. Runs dac's `authors_replay` example on it, which starts dac's learner
   from those parameters and steps it with `Agent::update_drawn` on the
   same batches and draws, printing each step's statistics and writing the
   parameters at `--params-at` steps.
5. Prints, per step, both sides' critic loss, mean and ensemble std of Q,
   bc loss, guidance loss, eta, q_norm and mean |guidance gradient|, the
   largest relative difference of each, and at the `--params-at` steps the
   largest relative difference of every parameter group.

Exit status 0 when every quantity agrees within `--rtol` (default 1e-3:
f32 products summed in other orders, and rounding amplified through a few
Adam steps; see docs/ALGORITHM.md section 4), 1 otherwise.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
from bench_update import load_learner  # noqa: E402

# The preset's settings, as their runs.sh passes them (hopper-medium-v2).
PRESETS = {
    "hopper-medium": dict(eta=1.0, eta_lr=0.001, bc_threshold=1.0, rho=1.5),
    "walker2d-medium": dict(eta=1.0, eta_lr=0.001, bc_threshold=1.0, rho=1.0),
    "halfcheetah-medium": dict(eta=1.0, eta_lr=0.001, bc_threshold=1.0, rho=0.0),
}

# (their info key, dac's StepStats name)
COMPARED = [
    ("critic_loss", "critic_loss"),
    ("qs", "q_mean"),
    ("qs_std", "q_std"),
    ("bc_loss", "bc_loss"),
    ("guidance_loss", "guidance_loss"),
    ("eta_after", "eta"),
    ("Q_norm", "q_norm"),
    ("Q_grad_abs", "grad_abs_mean"),
    ("critic_grad_norm", "critic_grad_norm"),
    ("actor_grad_norm", "actor_grad_norm"),
]

# Quantities that start near 0 (mean Q, the guidance term: a mean of
# products of either sign) are compared relative to at least this much.
FLOOR = {"q_mean": 1e-2, "guidance_loss": 1e-3}


def batches_from(args, obs_dim, act_dim, batch):
    if args.their_pipeline:
        # As equal_steps.py (their main.py): numpy's global generator seeded
        # 0, their D4RLDataset with scanning batches (the last batch of a
        # pass is short), iql_locomotion rewards.
        from data_compare import their_dataset

        np.random.seed(0)
        ds, tune = their_dataset(args.checkout, args.dataset)
        ds.rewards = tune(ds.rewards)
        while True:
            b = ds.sample(batch)
            yield dict(s=b.observations, a=b.actions, r=b.rewards, s2=b.next_observations, mask=b.masks)
    rng = np.random.default_rng(0)
    if args.dataset:
        import h5py

        with h5py.File(args.dataset, "r") as f:
            obs = np.asarray(f["observations"], np.float32)
            act = np.asarray(f["actions"], np.float32)
            rew = np.asarray(f["rewards"], np.float32).reshape(-1)
            term = np.asarray(f["terminals"], bool).reshape(-1)
            tout = np.asarray(f["timeouts"], bool).reshape(-1) if "timeouts" in f else np.zeros_like(term)
        act = np.clip(act, -1 + 1e-5, 1 - 1e-5)
        ok = np.flatnonzero(~tout[:-1])  # s' = the next row, within an episode
        while True:
            i = rng.choice(ok, batch)
            yield dict(s=obs[i], a=act[i], r=rew[i], s2=obs[i + 1], mask=1.0 - term[i].astype(np.float32))
    while True:
        yield dict(
            s=rng.standard_normal((batch, obs_dim)).astype(np.float32),
            a=rng.uniform(-0.9, 0.9, (batch, act_dim)).astype(np.float32),
            r=rng.standard_normal(batch).astype(np.float32),
            s2=rng.standard_normal((batch, obs_dim)).astype(np.float32),
            mask=(rng.uniform(size=batch) > 0.05).astype(np.float32),
        )


def dims(args):
    if args.dataset:
        import h5py

        with h5py.File(args.dataset, "r") as f:
            return f["observations"].shape[1], f["actions"].shape[1]
    return 11, 3


def flat(tree, prefix=""):
    out = {}
    for k, v in tree.items():
        if hasattr(v, "items"):
            out.update(flat(v, f"{prefix}{k}/"))
        else:
            out[f"{prefix}{k}"] = np.asarray(v, np.float32)
    return out


def dac_tensors(learner, heads):
    """Their actor, critic and targets under dac's checkpoint names
    (codec::visit_mlp: `prefix.l.w` in x out, `prefix.l.b` 1 x out)."""
    out = {}
    for actor, critic, tar in ((learner.actor, learner.critic, ""), (learner.actor_tar, learner.critic_tar, "_tar")):
        for k, v in net_tensors(actor.params, critic.params, heads).items():
            head, rest = k.split(".", 1)
            out[f"{head}{tar}.{rest}"] = v
    return out


def net_tensors(actor_params, critic_params, heads):
    a = flat(actor_params)
    c = flat(critic_params)
    out = {}

    def mlp(prefix, found, take):
        layers = sorted({k.split("/Dense_")[1].split("/")[0] for k in found}, key=int)
        for l in layers:
            w = take(f"Dense_{l}/kernel")
            b = take(f"Dense_{l}/bias")
            out[f"{prefix}.{l}.w"] = w
            out[f"{prefix}.{l}.b"] = b.reshape(1, -1)

    # DDPM: the time processor (16 -> 32 -> 32) is the first MLP built, the
    # noise predictor ([s, x, time] -> 256 x 3 -> d) the second.
    for mod, name in (("MLP_0", "time"), ("MLP_1", "net")):
        keys = [k for k in a if f"/{mod}/" in f"/{k}"]
        base = keys[0].split(f"{mod}/")[0] + mod + "/"
        mlp(f"actor.{name}", keys, lambda s, base=base: a[base + s])
    ckeys = [k for k in c if "Dense_" in k]
    cbase = ckeys[0].split("Dense_")[0]
    for h in range(heads):
        mlp(f"critic.{h}", ckeys, lambda s, h=h: c[cbase + s][h])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkout")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--dataset")
    ap.add_argument("--preset", default="hopper-medium", choices=sorted(PRESETS))
    ap.add_argument("--horizon", type=int, default=2_000_000, help="cosine decay steps of both learners")
    ap.add_argument("--ema-start", type=int, default=1000,
                    help="steps before the target actor starts to move (both learners)")
    ap.add_argument("--their-pipeline", action="store_true",
                    help="batches from their data path (D4RLDataset, scanning, iql_locomotion rewards; needs --dataset)")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--params-at", default="1,10")
    ap.add_argument("--rtol", type=float, default=1e-3)
    ap.add_argument("--out", help="folder for the trace and dac's output (default: a temporary one)")
    ap.add_argument("--json", action="store_true", help="print one JSON line per step instead of a table")
    args = ap.parse_args()
    if args.their_pipeline and not args.dataset:
        sys.exit("error: --their-pipeline reads --dataset FILE.hdf5")
    if not os.path.isfile(os.path.join(args.checkout, "agents", "dac.py")):
        sys.exit(f"error: {args.checkout} is not a checkout of Fang-Lin93/DAC (no agents/dac.py)")

    import jax

    jax.config.update("jax_platforms", "cpu")
    DACLearner, Batch = load_learner(args.checkout)
    from safetensors.numpy import load_file, save_file

    obs_dim, act_dim = dims(args)
    T, N, H = 5, 10, 10
    learner = DACLearner(
        np.zeros((1, obs_dim), np.float32), np.zeros((1, act_dim), np.float32), seed=0,
        lr_decay_steps=args.horizon, num_qs=H, num_q_samples=N, num_action_samples=10, T=T,
        Q_guidance="soft", q_tar="lcb", actor_lr=3e-4, critic_lr=3e-4, hidden_dims=(256, 256, 256),
        clip_grad_norm=1.0, discount=0.99, ema_tau=0.005, update_ema_every=5, step_start_ema=args.ema_start,
        **PRESETS[args.preset],
    )
    trace = dac_tensors(learner, H)

    drawn = []
    real_normal, real_randint = jax.random.normal, jax.random.randint

    # Their update stays jitted: each draw is sent to the host as it is
    # made (an ordered callback), so the recorded order is the draws' order.
    def recorder(kind, real):
        def draw(*a, **k):
            x = real(*a, **k)
            jax.debug.callback(lambda v: drawn.append((kind, np.asarray(v))), x, ordered=True)
            return x

        return draw

    normal, randint = recorder("normal", real_normal), recorder("randint", real_randint)

    # The global gradient norm before clipping, critic's then actor's: their
    # Model.apply_gradient, with the norm of the same gradient sent out first.
    import optax
    from networks.model import Model

    norms = []
    real_apply_gradient = Model.apply_gradient

    def apply_gradient(self, loss_fn):
        g, _ = jax.grad(loss_fn, has_aux=True)(self.params)
        jax.debug.callback(lambda v: norms.append(float(v)), optax.global_norm(g), ordered=True)
        return real_apply_gradient(self, loss_fn)

    Model.apply_gradient = apply_gradient

    jax.random.normal, jax.random.randint = normal, randint
    theirs = []
    gen = batches_from(args, obs_dim, act_dim, args.batch)
    B = args.batch
    params_at = sorted({int(x) for x in args.params_at.split(",") if x})
    their_params = {}
    out = args.out or tempfile.mkdtemp(prefix="dac-step-compare-")
    os.makedirs(out, exist_ok=True)
    # Their side's per-step rows as they come (a long run's first half).
    log = open(os.path.join(out, "authors.jsonl"), "w")
    try:
        if True:
            for k in range(1, args.steps + 1):
                b = next(gen)
                drawn.clear()
                norms.clear()
                info = learner.update(Batch(observations=b["s"], actions=b["a"], rewards=b["r"],
                                            masks=b["mask"], next_observations=b["s2"]))
                jax.effects_barrier()
                kinds = [d[0] for d in drawn]
                want = ["normal"] * (1 + T) + ["randint", "normal"]
                if kinds != want:
                    sys.exit(f"error: step {k}: their update drew {kinds}, expected {want}")
                B = len(b["s"])  # short at the end of a scanning pass
                start = drawn[0][1]
                # Their rows b N + n; dac's k B + i (sample n of state b).
                to_dac = lambda x: x.reshape(B, N, act_dim).transpose(1, 0, 2).reshape(B * N, act_dim)
                trace[f"step{k}.target_start"] = to_dac(start)
                for j in range(T - 1):  # their draws at t = T .. 2 (the one at t = 1 is unused)
                    trace[f"step{k}.target_z{j}"] = to_dac(drawn[1 + j][1])
                trace[f"step{k}.t"] = drawn[1 + T][1].reshape(B, 1).astype(np.float32)
                trace[f"step{k}.eps"] = drawn[2 + T][1].reshape(B, act_dim)
                for name, v in b.items():
                    trace[f"step{k}.{name}"] = np.ascontiguousarray(v, np.float32).reshape(B, -1)
                row = {key: float(np.asarray(v)) for key, v in info.items()}
                row["eta_after"] = float(np.asarray(learner.eta))
                if len(norms) != 2:
                    sys.exit(f"error: step {k}: {len(norms)} gradient norms, expected the critic's and the actor's")
                row["critic_grad_norm"], row["actor_grad_norm"] = norms
                theirs.append(row)
                log.write(json.dumps({"step": k, **row}) + "\n")
                log.flush()
                if k in params_at:
                    their_params[k] = dac_tensors(learner, H)
    finally:
        jax.random.normal, jax.random.randint = real_normal, real_randint
        Model.apply_gradient = real_apply_gradient

    log.close()
    path = os.path.join(out, "trace.safetensors")
    meta = dict(preset=args.preset, obs_dim=str(obs_dim), act_dim=str(act_dim), batch=str(args.batch),
                steps=str(args.steps), total_steps=str(args.horizon),
                actor_ema_start=str(args.ema_start), params_at=",".join(map(str, params_at)))
    save_file({k: np.ascontiguousarray(v) for k, v in trace.items()}, path, metadata=meta)
    exe = os.path.join(REPO, "target", "release", "examples", "authors_replay")
    if not os.path.exists(exe):
        subprocess.run(["cargo", "build", "--release", "--example", "authors_replay"], cwd=REPO, check=True)
    res = subprocess.run([exe, path, out], capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"error: authors_replay failed: {res.stderr.strip()}")
    ours = [json.loads(l) for l in res.stdout.splitlines() if l.startswith("{")]

    worst = {d: 0.0 for _, d in COMPARED}
    for k, (a, o) in enumerate(zip(theirs, ours), start=1):
        rel = {}
        for t, d in COMPARED:
            rel[d] = abs(a[t] - o[d]) / max(abs(a[t]), abs(o[d]), FLOOR.get(d, 1e-8))
            worst[d] = max(worst[d], rel[d])
        if args.json:
            print(json.dumps({"step": k, "authors": {d: a[t] for t, d in COMPARED},
                              "dac": {d: o[d] for _, d in COMPARED}, "rel": rel}))
        else:
            cells = "  ".join(f"{d} {a[t]:.6g}/{o[d]:.6g}" for t, d in COMPARED)
            print(f"step {k}: {cells}  max rel {max(rel.values()):.1e}")
    bad = [d for d, r in worst.items() if r > args.rtol]
    param_rel = {}
    # Per parameter group: |ours - theirs| / |theirs| over all its entries
    # (L2). The largest single entry is no measure here: Adam's first steps
    # move every weight by about the learning rate whatever its gradient's
    # size, so a gradient near 0 whose sign rounding flips moves by 2 lr.
    for k in params_at:
        if k > args.steps:
            continue
        ours_p = load_file(os.path.join(out, f"params-{k}.safetensors"))
        sums = {}
        for name, v in their_params[k].items():
            group = name.split(".")[0]
            d2, v2 = sums.get(group, (0.0, 0.0))
            sums[group] = (d2 + float(((ours_p[name] - v).astype(np.float64) ** 2).sum()),
                           v2 + float((v.astype(np.float64) ** 2).sum()))
        for group, (d2, v2) in sums.items():
            param_rel[(k, group)] = (d2 / max(v2, 1e-30)) ** 0.5
    for (k, g), r in sorted(param_rel.items()):
        print(f"params after step {k}: {g} relative L2 difference {r:.1e}")
        if r > args.rtol:
            bad.append(f"{g}@{k}")
    print(json.dumps({"steps": args.steps, "max_rel": worst,
                      "params_max_rel": {f"{g}@{k}": r for (k, g), r in param_rel.items()},
                      "agree": not bad, "rtol": args.rtol}))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
