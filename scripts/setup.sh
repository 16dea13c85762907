#!/usr/bin/env bash
# Installs what the build and the tests need beyond the Rust toolchain, only where it
# is missing. Safe to run repeatedly. Debian packages: the HDF5 C library (1.10, with
# its high-level library for SOFA dimension scales) and pkg-config; Chromium for the
# headless check of the report page (cli/tests/report_chromium.rs; PINNA_SKIP_CHROMIUM=1
# skips it, e.g. without apt). Python packages for the peer checks (meshio, h5py, scipy,
# sofar, OpenEXR, pydicom, and OpenCV for regenerating validation/reference/) go into
# the user site when pip exists; numpy, scipy and OpenCV pinned to the versions that
# wrote validation/reference/. Under CI=true the tests fail where one is missing.
set -euo pipefail

need_apt=()
pkg-config --exists hdf5 2>/dev/null || need_apt+=(libhdf5-dev)
command -v pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]} (apt-get)" >&2
  SUDO=""
  [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# Chromium without its recommends (upower, mesa, printing tools, ...): headless needs none.
if [ "${PINNA_SKIP_CHROMIUM:-0}" != 1 ] &&
  ! command -v chromium >/dev/null 2>&1 &&
  ! command -v chromium-browser >/dev/null 2>&1 &&
  ! command -v google-chrome >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing chromium (apt-get; PINNA_SKIP_CHROMIUM=1 skips)" >&2
    SUDO=""
    [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null
  else
    echo "setup: no apt-get; install Chromium yourself or the report's browser check is skipped" >&2
  fi
fi

# Slurm (slurmctld, slurmd, slurm-client, munge) for the end-to-end test of `pinna batch
# slurm` (cli/tests/slurm_cli.rs), which starts its own single-node cluster with
# scripts/slurm_local.sh. PINNA_SKIP_SLURM=1 skips the install and the test.
if [ "${PINNA_SKIP_SLURM:-0}" != 1 ]; then
  bash "$(dirname "$0")/slurm_local.sh" install ||
    echo "setup: Slurm install failed (cli/tests/slurm_cli.rs fails; PINNA_SKIP_SLURM=1 skips it)" >&2
fi

if [ "${PINNA_SKIP_PYTHON:-0}" != 1 ] && command -v python3 >/dev/null 2>&1; then
  missing=$(python3 - <<'PY'
import importlib.util
# numpy, scipy and OpenCV at the versions that wrote validation/reference/ (its README).
mods = {"meshio": "meshio", "h5py": "h5py", "numpy": "numpy==2.4.6", "scipy": "scipy==1.17.1", "sofar": "sofar", "OpenEXR": "OpenEXR", "pydicom": "pydicom", "cv2": "opencv-python-headless==5.1.0.95"}
print(" ".join(p for m, p in mods.items() if importlib.util.find_spec(m) is None))
PY
)
  if [ -n "$missing" ]; then
    echo "setup: pip install $missing" >&2
    python3 -m pip install -q $missing >&2 || echo "setup: pip install failed; Python peer checks will be skipped (and fail under CI=true)" >&2
  fi
  bash "$(dirname "$0")/../validation/peers/bempp/setup.sh" >&2 || echo "setup: bempp-cl peer install failed (validation/tests/bem_peer.rs fails under CI=true)" >&2
fi
