#!/usr/bin/env bash
# The speed ratio against the authors' JAX code, measured side by side:
# `dac-bench` and the authors' learner (scripts/authors/bench_update.py) at
# the official settings, alternating, ROUNDS rounds of SECONDS each, on the
# same cores in one sitting.
#
#   scripts/authors/side_by_side.sh AUTHORS_CHECKOUT [ROUNDS] [SECONDS]
#
# AUTHORS_CHECKOUT is a checkout of github.com/Fang-Lin93/DAC (not fetched
# here: nothing downloads at run time but the Python packages below, from
# the package registry, into .venv-authors). Prints each run's JSON line and
# a last line per round with the ratio; dac-bench's line includes the
# machine's f32 product speed that moment (gemm_gflops).
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
checkout="${1:?usage: side_by_side.sh AUTHORS_CHECKOUT [ROUNDS] [SECONDS]}"
rounds="${2:-2}"
seconds="${3:-20}"
[ -f "$checkout/agents/dac.py" ] || { echo "error: $checkout is not a checkout of Fang-Lin93/DAC (no agents/dac.py)" >&2; exit 2; }
venv="$here/.venv-authors"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --upgrade pip
  # The learner's imports (flax, optax, orbax) at versions that run on
  # jax 0.10.2, the jax of the test venv.
  "$venv/bin/pip" install -q jax==0.10.2 jaxlib==0.10.2 flax==0.12.8 optax==0.2.9 \
    orbax-checkpoint==0.12.13 tqdm==4.67.1
fi
cd "$here"
cargo build --release --bin dac-bench >/dev/null
out="$(mktemp -d)"
for r in $(seq 1 "$rounds"); do
  ./target/release/dac-bench --seconds "$seconds" --threads 2 --json "$out/dac-$r.json" >/dev/null
  "$venv/bin/python" scripts/authors/bench_update.py "$checkout" --seconds "$seconds" > "$out/jax-$r.json"
  python3 - "$out/dac-$r.json" "$out/jax-$r.json" "$r" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); j = json.loads(open(sys.argv[2]).read().strip().splitlines()[-1])
du, ju = d["updates_per_s"], j["updates_per_s"]
da, ja = d["act_ms"], j["act_ms"]
print(json.dumps({"round": int(sys.argv[3]), "dac": du, "dac_act_ms": da, "gemm_gflops": d["gemm_gflops"],
                  "authors_jax": ju, "authors_act_ms": ja}))
print(f"round {sys.argv[3]}: dac-bench {du['median']:.2f} ({du['min']:.2f}-{du['max']:.2f}) updates/s, "
      f"authors' JAX {ju['median']:.2f} ({ju['min']:.2f}-{ju['max']:.2f}), ratio {du['median'] / ju['median']:.2f}x, "
      f"f32 products {d['gemm_gflops']:.0f} GFLOP/s; act one state {da['median']:.3f} ms vs "
      f"{ja['median']:.3f} ms, ratio {ja['median'] / da['median']:.2f}x")
PY
done
