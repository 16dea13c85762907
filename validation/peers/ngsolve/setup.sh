#!/usr/bin/env bash
# Install the NGSolve peer (PyPI `ngsolve`, which brings `netgen-mesher`, plus `mkl`
# for its PARDISO sparse direct solver) into the user site, only if missing.
# Idempotent: a second run checks and exits 0 without touching pip.
# Usage: bash validation/peers/ngsolve/setup.sh   (PYTHON=python3.11 to pick another)
set -euo pipefail
PY=${PYTHON:-python3}

if ! command -v "$PY" >/dev/null 2>&1; then
    echo "setup.sh: '$PY' not found; install Python 3 (>= 3.9) or set PYTHON=..." >&2
    exit 1
fi

source "$(dirname "${BASH_SOURCE[0]}")/../pip_install.sh"
have_pardiso() {  # ngsolve can factor with PARDISO (needs the mkl package)
    "$PY" - >/dev/null 2>&1 <<'PY'
from ngsolve import *
from netgen.geom2d import unit_square
mesh = Mesh(unit_square.GenerateMesh(maxh=0.2))
fes = H1(mesh, order=2, dirichlet=".*", complex=True)
u, v = fes.TnT()
a = BilinearForm((grad(u)*grad(v) - 10*u*v)*dx).Assemble()
inv = a.mat.Inverse(fes.FreeDofs(), inverse="pardiso")
assert type(inv).__name__ == "MKLPardiso"
PY
}

missing=()
have numpy || missing+=(numpy)
have scipy || missing+=(scipy)
have ngsolve || missing+=(ngsolve)
if [ ${#missing[@]} -eq 0 ] && have_pardiso; then
    echo "setup.sh: ngsolve $("$PY" -c 'import ngsolve; print(ngsolve.__version__)') with PARDISO already installed"
    exit 0
fi
have_pardiso || missing+=(mkl)

pip_install "setup.sh" "${missing[@]}"
if ! have ngsolve; then
    echo "setup.sh: ngsolve installed but does not import; try: $PY -c 'import ngsolve'" >&2
    exit 1
fi
if ! have_pardiso; then
    echo "setup.sh: ngsolve imports but PARDISO does not work (mkl missing or wrong version);" >&2
    echo "  the peer falls back to UMFPACK (about 5x slower): sphere_monopole.py --inverse umfpack" >&2
    exit 1
fi
echo "setup.sh: ngsolve $("$PY" -c 'import ngsolve; print(ngsolve.__version__)') with PARDISO ready"
