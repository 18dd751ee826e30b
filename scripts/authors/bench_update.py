"""Updates per second of the authors' JAX DAC learner at the official settings.

    python bench_update.py AUTHORS_CHECKOUT [--seconds S] [--window W]

AUTHORS_CHECKOUT is a checkout of github.com/Fang-Lin93/DAC. The learner is
built as their main.py builds it (obs 17, act 6, batch 256, 256 x 3 Mish,
N_q 10 heads, T 5, 10 Q samples, soft guidance, LCB target with rho 1,
cosine learning-rate decay over 2M steps) and updated on random batches in
memory (no dataset, no environment: the learner's update alone, as
`dac-bench` times ours). Their package's `__init__` and dataset modules
import gym and d4rl; only the modules the learner needs are loaded here
(TensorFlow Probability, imported but unused by the critic, is stubbed).
Prints one JSON line: updates/s median, min, max over timed windows, and
the latency of acting on one state (median, p10, p90 over 200 calls).
"""

import argparse
import json
import os
import sys
import time
import types

import numpy as np


def load_learner(checkout):
    sys.path.insert(0, checkout)
    # `agents/__init__.py` imports every learner; `datasets/__init__.py`
    # imports gym and d4rl. The DAC learner needs neither.
    pkg = types.ModuleType("agents")
    pkg.__path__ = [os.path.join(checkout, "agents")]
    sys.modules["agents"] = pkg

    # networks/critics.py imports TensorFlow Probability only to name
    # `tfd = tfp.distributions`, which the critic never uses; TFP 0.25 does
    # not import under jax 0.10, so an empty stand-in is enough.
    tfp = types.ModuleType("tensorflow_probability")
    sub = types.ModuleType("tensorflow_probability.substrates")
    tjax = types.ModuleType("tensorflow_probability.substrates.jax")
    tjax.distributions = None
    tjax.bijectors = None
    sub.jax = tjax
    tfp.substrates = sub
    sys.modules.update(
        {
            "tensorflow_probability": tfp,
            "tensorflow_probability.substrates": sub,
            "tensorflow_probability.substrates.jax": tjax,
        }
    )
    from networks.types import Batch

    ds = types.ModuleType("datasets")
    ds.Batch = Batch
    sys.modules["datasets"] = ds
    from agents.dac import DACLearner

    return DACLearner, Batch


def main():
    p = argparse.ArgumentParser()
    p.add_argument("checkout")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--window", type=int, default=5)
    p.add_argument("--act-calls", type=int, default=200)
    a = p.parse_args()
    import jax

    DACLearner, Batch = load_learner(a.checkout)
    obs_dim, act_dim, batch = 17, 6, 256
    rng = np.random.default_rng(0)
    agent = DACLearner(
        rng.standard_normal((1, obs_dim)).astype(np.float32),
        rng.uniform(-1, 1, (1, act_dim)).astype(np.float32),
        seed=0,
        lr_decay_steps=2_000_000,
        num_qs=10,
        num_q_samples=10,
        num_action_samples=10,
        T=5,
        eta=1.0,
        rho=1.0,
        bc_threshold=1.0,
        Q_guidance="soft",
        q_tar="lcb",
    )

    def make_batch():
        return Batch(
            observations=rng.standard_normal((batch, obs_dim)).astype(np.float32),
            actions=rng.uniform(-1, 1, (batch, act_dim)).astype(np.float32),
            rewards=rng.standard_normal(batch).astype(np.float32),
            masks=np.ones(batch, np.float32),
            next_observations=rng.standard_normal((batch, obs_dim)).astype(np.float32),
        )

    batches = [make_batch() for _ in range(16)]

    def sync(info):
        jax.block_until_ready(jax.tree_util.tree_leaves(agent.actor.params))
        jax.block_until_ready(jax.tree_util.tree_leaves(agent.critic.params))
        return info

    # Compilation and warm-up: the first updates (and the EMA branch after
    # step_start_ema) compile; time only after both variants ran.
    for i in range(12):
        sync(agent.update(batches[i % len(batches)]))
    rates = []
    start = time.perf_counter()
    k = 0
    while not rates or time.perf_counter() - start < a.seconds:
        t = time.perf_counter()
        for _ in range(a.window):
            info = agent.update(batches[k % len(batches)])
            k += 1
        sync(info)
        rates.append(a.window / (time.perf_counter() - t))
    rates.sort()
    # Acting on one state as their evaluation does (sample_actions: 10
    # candidates, the argmax of the target critics), after two warm-up calls.
    one = rng.standard_normal(obs_dim).astype(np.float32)
    for _ in range(2):
        np.asarray(agent.sample_actions(one, temperature=0))
    lat = []
    for _ in range(a.act_calls):
        t = time.perf_counter()
        np.asarray(agent.sample_actions(one, temperature=0))
        lat.append((time.perf_counter() - t) * 1e3)
    lat.sort()
    print(
        json.dumps(
            {
                "impl": "authors-jax",
                "jax": jax.__version__,
                "devices": [str(d) for d in jax.devices()],
                "updates_per_s": {
                    "median": float(np.median(rates)),
                    "min": rates[0],
                    "max": rates[-1],
                },
                "windows": len(rates),
                "act_ms": {
                    "median": float(np.median(lat)),
                    "p10": float(np.percentile(lat, 10)),
                    "p90": float(np.percentile(lat, 90)),
                },
            }
        )
    )


if __name__ == "__main__":
    main()
