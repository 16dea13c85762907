#!/usr/bin/env bash
# Runs the main job on the built-in synthetic phantom (`pinna demo`), after installing
# what the build needs. Extra arguments go to `pinna demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
PINNA_SKIP_PYTHON=1 scripts/setup.sh
cargo run --release --locked -p pinna -- demo "$@"
