#!/usr/bin/env bash
# Fresh machine -> the main job: set-up, release build, then `dac` with its
# built-in default (the paper's 2-D bandit demo). Extra arguments go to `dac`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release --bin dac
exec ./target/release/dac "$@"
