#!/usr/bin/env bash
# The thin-walled cavity of issue 14 (open spherical shell, validation/peers/bempp/make_shell.py)
# solved by the cut-cell FEM at several resolutions and compared with the bempp-cl BEM
# reference stored in validation/peers/bempp/results (fine mesh h = 0.35 mm).
# Usage: scripts/bench_shell_fem_bem.sh OUTDIR "PPW ..."
set -euo pipefail
out=$1; ppws=$2
here=$(cd "$(dirname "$0")/.." && pwd)
res=$here/validation/peers/bempp/results
ex=${CUTCELL_STL:-$here/target/release/examples/cutcell_stl}
mkdir -p "$out"
printf "| source mm | f kHz | nodes/λ | unknowns | extra | IDR its | setup s | solve s | RMS dB vs BEM | −3 dB IoU | peak off ° | peak ratio |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
for src in "0 0,0,0" "1 1,0.5,0"; do
  set -- $src
  for f in 60000 80000; do
    for p in $ppws; do
      j=$out/fem_src$1_${f}_$p.json
      [ -s "$j" ] || OUT=$j "$ex" "$res/shell_h035.stl" "$2" "$f" "$p" 2> "$j.log"
      python3 - "$res/shell_h035_src$1_${f}Hz.json" "$j" "$2" "$f" "$p" "$here" <<'PY'
import json, sys
sys.path.insert(0, sys.argv[6] + "/validation/compare")
from compare_patterns import load, compare
j = json.load(open(sys.argv[2]))
rd, r = load(sys.argv[1], 0); td, t = load(sys.argv[2], 0)
m = compare(rd, r, td, t)
print(f"| {sys.argv[3]} | {int(sys.argv[4])//1000} | {sys.argv[5]} | {j['unknowns']} | {j['extra']} | {j['iterations']} | {j['setup_s']:.1f} | {j['solve_s']:.1f} | {m['rms_db']:.2f} | {m['mainlobe_iou']:.2f} | {m['peak_offset_deg']:.0f} | {m['peak_ratio']:.3f} |")
PY
    done
  done
done
