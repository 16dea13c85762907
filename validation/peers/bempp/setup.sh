#!/usr/bin/env bash
# Install the bempp-cl peer into the user site, only what is missing:
#   bempp-cl 0.4.2 (PyPI; numba backend, no OpenCL needed; brings numba/llvmlite),
#   numpy, scipy, meshio, and fast-simplification 0.2.0 (quadric decimation of large STLs).
# Checked on Python 3.11 (numpy 2.4, scipy 1.17, numba 0.68.1). Idempotent: a second run
# only checks the imports and exits 0. After an install a smoke test assembles a tiny
# Helmholtz operator.
# Usage: bash validation/peers/bempp/setup.sh [--extras]   (PYTHON=python3.11 to pick another)
#   --extras also installs what the ear-geometry benchmarks use (not the tests):
#   pymeshlab 2025.7.post1 (isotropic remeshing, farfield.py --remesh) and pyopencl with
#   pocl-binary-distribution (a CPU OpenCL for bempp-cl's opencl kernels, --device opencl).
set -euo pipefail
EXTRAS=0
[ "${1:-}" = --extras ] && EXTRAS=1
PY=${PYTHON:-python3}
BEMPP_PIN="bempp-cl==0.4.2"
FS_PIN="fast-simplification==0.2.0"

if ! command -v "$PY" >/dev/null 2>&1; then
    echo "bempp setup.sh: '$PY' not found; install Python 3 (>= 3.9) or set PYTHON=..." >&2
    exit 1
fi

source "$(dirname "${BASH_SOURCE[0]}")/../pip_install.sh"
bempp_version() {
    "$PY" -c 'import importlib.metadata as m; print(m.version("bempp-cl"))' 2>/dev/null || true
}

missing=()
have numpy || missing+=(numpy)
have scipy || missing+=(scipy)
have meshio || missing+=(meshio)
if ! have bempp_cl.api || [ "$(bempp_version)" != "${BEMPP_PIN#bempp-cl==}" ]; then
    missing+=("$BEMPP_PIN")
fi
have fast_simplification || missing+=("$FS_PIN")
if [ "$EXTRAS" = 1 ]; then
    have pymeshlab || missing+=("pymeshlab==2025.7.post1")
    have pyopencl || missing+=(pyopencl)
    "$PY" -c 'import pyopencl as cl; assert cl.get_platforms()' >/dev/null 2>&1 ||
        missing+=(pocl-binary-distribution)
fi

if [ ${#missing[@]} -eq 0 ]; then
    echo "bempp setup.sh: bempp-cl $(bempp_version) and fast-simplification already installed"
    exit 0
fi
pip_install "bempp setup.sh" "${missing[@]}"

if ! have bempp_cl.api; then
    echo "bempp setup.sh: bempp-cl installed but does not import; try: $PY -c 'import bempp_cl.api'" >&2
    exit 1
fi
# Smoke test: an 8-triangle Helmholtz double layer with the numba backend (JIT ~30 s CPU).
if ! NUMBA_NUM_THREADS=2 NUMBA_OPT=1 "$PY" - >/dev/null 2>&1 <<'PY'
import numpy as np
import bempp_cl.api as bempp
g = bempp.shapes.regular_sphere(0)
s = bempp.function_space(g, "P", 1)
m = bempp.operators.boundary.helmholtz.double_layer(s, s, s, 1.0).weak_form().to_dense()
n = g.number_of_vertices
assert m.shape == (n, n) and np.all(np.isfinite(m)) and abs(m).max() > 0
PY
then
    echo "bempp setup.sh: bempp-cl imports but cannot assemble an operator (numba/llvmlite mismatch?);" >&2
    echo "  try: $PY -c 'import bempp_cl.api as b; print(b.shapes.regular_sphere(0))'" >&2
    exit 1
fi
echo "bempp setup.sh: bempp-cl $(bempp_version) (numba backend) ready"
