#!/usr/bin/env bash
# Cut-cell convergence on an exported ear surface (issue 14): one solve per
# (frequency, nodes/λ[, lattice shift]) with acoustics/examples/cutcell_stl (5° cell-centre
# grid, the BEM peer's layout), then every pattern against the finest of its frequency
# (validation/compare/compare_patterns.py).
# Usage: scripts/bench_phantom_cutcell.sh OUTDIR SURFACE.stl X,Y,Z(mm) "F1 F2 ..." "P1 P2 ..." ["S1 S2 ..."]
#   SURFACE.stl from `pinna beampattern --shape SHAPE.h5 ... --write-surface SURFACE.stl`;
#   the optional shifts (a,b,c: the lattice moved by (a,b,c)·h) are run at the first P.
set -euo pipefail
out=$1; stl=$2; src=$3; freqs=$4; ppws=$5; shifts=${6:-}
here=$(cd "$(dirname "$0")/.." && pwd)
bin=$here/target/release/examples/cutcell_stl
[ -x "$bin" ] || (cd "$here" && cargo build --release -p acoustics --example cutcell_stl)
mkdir -p "$out"
row() { # test ref freq ppw shift label
  python3 - "$@" "$here" <<'PY'
import json, sys
sys.path.insert(0, sys.argv[7] + "/validation/compare")
from compare_patterns import load, compare
t = json.load(open(sys.argv[1]))
rd, r = load(sys.argv[2], 0); td, u = load(sys.argv[1], 0)
m = compare(rd, r, td, u)
print(f"| {float(sys.argv[3])/1e3:g} | {sys.argv[4]} | {sys.argv[5]} | {t['unknowns']} | {t['extra']} | {t['iterations']} | {t['setup_s']:.1f} | {t['solve_s']:.1f} | {sys.argv[6]} | {m['rms_db']:.2f} | {m['mainlobe_iou']:.2f} | {m['peak_offset_deg']:.0f} | {m['peak_ratio']:.3f} |")
PY
}
run() { # file freq ppw shift
  [ -s "$1.json" ] || SHIFT=$4 OUT=$1.json "$bin" "$stl" "$src" "$2" "$3" > "$1.log" 2>&1
}
for f in $freqs; do
  for p in $ppws; do run "$out/f${f}_p${p}" "$f" "$p" 0,0,0; done
  p0=${ppws%% *}
  for s in $shifts; do run "$out/f${f}_p${p0}_s${s}" "$f" "$p0" "$s"; done
done
printf "| f kHz | nodes/λ | shift (h) | unknowns | extra | IDR its | setup s | solve s | vs | RMS dB | −3 dB IoU | peak off ° | peak ratio |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
for f in $freqs; do
  finest=""; for p in $ppws; do finest=$p; done
  p0=${ppws%% *}
  for p in $ppws; do
    refs="$finest"
    p15=$(python3 -c "print(f'{1.5*$p:g}')")
    [ -s "$out/f${f}_p${p15}.json" ] && [ "$p15" != "$finest" ] && refs="$p15 $finest"
    for q in $refs; do
      [ "$q" = "$p" ] && continue
      row "$out/f${f}_p${p}.json" "$out/f${f}_p${q}.json" "$f" "$p" 0,0,0 "$q nodes/λ"
    done
  done
  for s in $shifts; do
    row "$out/f${f}_p${p0}_s${s}.json" "$out/f${f}_p${p0}.json" "$f" "$p0" "$s" "shift 0,0,0"
  done
done
