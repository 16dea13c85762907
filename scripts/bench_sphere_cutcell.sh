#!/usr/bin/env bash
# The analytic case through the cut-cell boundary (issue 14 goal "0.5 dB at every ka in
# 2…12"): a rigid sphere (icosphere STL, validation/compare/sphere_series_check.py) with a
# monopole at r0 = R0·a, 80 kHz, solved by acoustics/examples/cutcell_stl at P nodes/λ and
# compared with the exact series on the 5° az/el grid.
# Usage: scripts/bench_sphere_cutcell.sh OUTDIR "KA ..." "P ..." [R0=1.5] [NU=24]
set -euo pipefail
out=$1; kas=$2; ppws=$3; r0=${4:-1.5}; nu=${5:-24}
here=$(cd "$(dirname "$0")/.." && pwd)
bin=$here/target/release/examples/cutcell_stl
chk=$here/validation/compare/sphere_series_check.py
[ -x "$bin" ] || (cd "$here" && cargo build --release -p acoustics --example cutcell_stl)
mkdir -p "$out"
echo "| ka | r0/a | nodes/λ | unknowns | IDR its | setup s | solve s | RMS dB (polar) | max dB | RMS dB (map, cos-weighted) | −3 dB IoU | peak ratio |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
for ka in $kas; do
  stl=$out/sphere_ka$ka.stl
  src=$(python3 "$chk" stl --ka "$ka" --r0 "$r0" --nu "$nu" --out "$stl")
  for p in $ppws; do
    j=$out/fem_ka${ka}_r${r0}_p$p.json
    [ -s "$j" ] || OUT=$j "$bin" "$stl" "$src" 80000 "$p" > "$j.log" 2>&1
    python3 "$chk" check --ka "$ka" --r0 "$r0" --fem "$j" | python3 -c "
import json, sys
m = json.load(sys.stdin)
print(f\"| {m['ka']:g} | {m['r0_over_a']:g} | $p | {m['unknowns']} | {m['iterations']} | {m['setup_s']:.1f} | {m['solve_s']:.1f} | {m['rms_db_polar']:.3f} | {m['max_db']:.3f} | {m['rms_db']:.3f} | {m['mainlobe_iou']:.2f} | {m['peak_ratio']:.4f} |\")"
  done
done
