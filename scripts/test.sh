#!/usr/bin/env bash
# Fresh machine -> the whole test suite: set-up (with the parity-test venv),
# then every test in release mode (the numerical tests train networks; debug
# builds are far too slow for that).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --tests
# The one-node Slurm cluster of tests/it/sweep_slurm.rs. If it does not come up
# the suite still runs; that test then fails under CI=true and skips otherwise.
bash scripts/slurm-up.sh || echo "test.sh: scripts/slurm-up.sh failed (see above)" >&2
cargo test --release --all-targets
# The examples in the docs (cargo test --all-targets does not run them).
cargo test --release --doc
# The Python API's tests (python/tests), against the binary just built.
.venv/bin/python -m pytest -q python/tests
