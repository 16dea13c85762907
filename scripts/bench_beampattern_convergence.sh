#!/usr/bin/env bash
# Self-convergence of a beampattern under grid refinement (issue 14): solves one shape
# at one frequency for each nodes-per-wavelength value and compares every pattern with
# the finest (validation/compare/compare_patterns.py: RMS dB above −20 dB, −3 dB mainlobe
# IoU, peak direction and level).
# Usage: scripts/bench_beampattern_convergence.sh OUTDIR FREQ_HZ "PPW1 PPW2 ..." GEOMETRY_ARGS...
#   GEOMETRY_ARGS e.g. --shape d/shapes/frame_04.h5 --source X,Y,Z [--boundary staircase]
set -euo pipefail
out=$1; freq=$2; ppws=$3; shift 3
mkdir -p "$out"
bin=${PINNA:-target/release/pinna}
here=$(cd "$(dirname "$0")/.." && pwd)
finest=""
for p in $ppws; do
  f="$out/bp_${p}.h5"
  if [ ! -s "$f" ]; then
    "$bin" beampattern "$@" --freqs "$freq" --ppw "$p" --dir-step 5 --out "$f" --json --quiet > "$out/bp_${p}.json"
  fi
  finest=$f
done
printf "| nodes/λ | unknowns | extra copies | iterations | setup s | solve s | far field s | RMS dB vs finest | −3 dB IoU | peak off ° | peak ratio |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
for p in $ppws; do
  f="$out/bp_${p}.h5"
  python3 - "$out/bp_${p}.json" "$finest" "$f" "$p" "$here" <<'PY'
import json, sys
sys.path.insert(0, sys.argv[5] + "/validation/compare")
from compare_patterns import load, compare
j = json.load(open(sys.argv[1]))["solves"][0]
rd, r = load(sys.argv[2], 0); td, t = load(sys.argv[3], 0)
m = compare(rd, r, td, t)
print(f"| {sys.argv[4]} | {j['unknowns']} | {j.get('extra_unknowns', 0)} | {j['iterations']} | {j['setup_seconds']:.1f} | {j['solve_seconds']:.1f} | {j['farfield_seconds']:.1f} | {m['rms_db']:.2f} | {m['mainlobe_iou']:.2f} | {m['peak_offset_deg']:.0f} | {m['peak_ratio']:.3f} |")
PY
done
