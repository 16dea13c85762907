#!/usr/bin/env bash
# FEM against the BEM peer on ear geometry (issue 14, item 2): an exported ear surface is
# remeshed isotropically for the BEM at two edge lengths (bempp-cl, Burton–Miller,
# validation/peers/bempp/farfield.py --remesh), the finer BEM mesh is the surface the
# cut-cell FEM solves too (acoustics/examples/cutcell_stl), so both solve the same
# geometry; then BEM coarse vs fine (the reference's own error) and every FEM pattern
# against the fine BEM (validation/compare/compare_patterns.py).
# Usage: scripts/bench_phantom_bem.sh OUTDIR SURFACE.stl X,Y,Z(mm) "F1 F2 ..." "L_COARSE L_FINE" "P1 P2 ..."
#   SURFACE.stl (mm) from `pinna beampattern --shape SHAPE.h5 ... --write-surface SURFACE.stl`;
#   L in mm; BEM_DEVICE=numba|opencl (default opencl; needs setup.sh --extras).
#   Stages: BEM_ONLY=1 stops after the BEM runs; the FEM reuses finished files.
set -euo pipefail
out=$1; stl=$2; src=$3; freqs=$4; lens=$5; ppws=$6
here=$(cd "$(dirname "$0")/.." && pwd)
bin=$here/target/release/examples/cutcell_stl
peer=$here/validation/peers/bempp
bash "$peer/setup.sh" --extras >&2
mkdir -p "$out"
set -- $lens
lc=$1; lf=$2
# one run per edge length: the surface is remeshed once, the operators assembled per frequency
for l in "$lc" "$lf"; do
  done_all=1
  for f in $freqs; do [ -s "$out/bem_L${l}_${f}Hz.json" ] || done_all=0; done
  [ "$done_all" = 1 ] || NUMBA_NUM_THREADS=2 python3 "$peer/farfield.py" --stl "$stl" --scale 1e-3 \
    --remesh "$l" --device "${BEM_DEVICE:-opencl}" --save-mesh "$out/bem_L$l.stl" \
    --source="$src" --freq $freqs --dir-step 5 --out "$out/bem_L${l}_{freq}Hz.json" 2> "$out/bem_L$l.log"
done
[ "${BEM_ONLY:-0}" = 1 ] && exit 0
[ -x "$bin" ] || (cd "$here" && cargo build --release -p acoustics --example cutcell_stl)
row() { # test.json ref.json label...
  python3 - "$@" "$here" <<'PY'
import json, sys
sys.path.insert(0, sys.argv[-1] + "/validation/compare")
from compare_patterns import load, compare
t = json.load(open(sys.argv[1]))
rd, r = load(sys.argv[2], 0); td, u = load(sys.argv[1], 0)
m = compare(rd, r, td, u)
size = f"{t['triangles']} triangles" if "triangles" in t else f"{t['unknowns']} unknowns"
secs = t.get("solve_s", 0.0) + t.get("setup_s", 0.0)
print(f"| {' | '.join(sys.argv[3:-1])} | {size} | {secs:.0f} | {m['rms_db']:.2f} | {m['mainlobe_iou']:.2f} | {m['peak_offset_deg']:.0f} | {m['peak_ratio']:.3f} |")
PY
}
for f in $freqs; do
  for p in $ppws; do
    j=$out/fem_p${p}_${f}Hz.json
    [ -s "$j" ] || OUT=$j "$bin" "$out/bem_L$lf.stl" "$src" "$f" "$p" > "$j.log" 2>&1
  done
done
echo "| f kHz | pattern | against | size | s | RMS dB | −3 dB IoU | peak off ° | peak ratio |"
echo "|---|---|---|---|---|---|---|---|---|"
for f in $freqs; do
  k=$(python3 -c "print(f'{$f/1e3:g}')")
  ref=$out/bem_L${lf}_${f}Hz.json
  row "$out/bem_L${lc}_${f}Hz.json" "$ref" "$k" "BEM, L = $lc mm" "BEM, L = $lf mm"
  for p in $ppws; do
    row "$out/fem_p${p}_${f}Hz.json" "$ref" "$k" "FEM cut cells, $p nodes/λ" "BEM, L = $lf mm"
  done
done
