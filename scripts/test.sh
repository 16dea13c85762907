#!/usr/bin/env bash
# The project's test command (README, .ci/run): install what is missing, then run the
# whole workspace's tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --workspace --locked "$@"
