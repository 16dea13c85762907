#!/usr/bin/env bash
# The project's test command (README, .ci/run): install what is missing, then run the
# whole workspace's tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# setup.sh installed Chromium, so the report check must not skip silently (opt out
# with PINNA_SKIP_CHROMIUM=1 where no browser can be installed).
if [ "${PINNA_SKIP_CHROMIUM:-0}" != 1 ]; then
  export PINNA_REQUIRE_CHROMIUM=1
fi
cargo test --workspace --locked "$@"
# The bat-head STL may not be copied into the repository: its test is ignored by default
# and run here by name where the file is beside the workspace (in the dev profile, without
# the arguments given to this script).
if [ -f ../shared/data/bat-head-sonotracelab.stl ]; then
  cargo test -p deform --test volume_io --locked -- --ignored bat_head_stl_volume
else
  echo "not run: deform volume_io bat_head_stl_volume (../shared/data/bat-head-sonotracelab.stl is absent)"
fi
