#!/usr/bin/env bash
# Fresh machine -> the whole test suite: set-up (with the parity-test venv),
# then every test in release mode (the numerical tests train networks; debug
# builds are far too slow for that).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --tests
cargo test --release --all-targets
