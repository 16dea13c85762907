#!/usr/bin/env bash
# Issue 15, the smaller measurements beside scripts/bench_joint_fit.sh, on the phantoms
# it made (OUT of that script; σ = 1 px):
#  1. the 25 % rule's θ against the sweep range it is fitted over (--theta-range) and
#     the span it reads (--threshold-span), 0.3 mm phantoms;
#  2. the dot footprint (--landmark-footprint dot) against the element one, 0.25 mm.
# Usage: scripts/bench_joint_fit_extra.sh OUT "SEEDS"
# Writes OUT/<h>/<seed>/1/extra-<name>.json; prints per-instant θ and truth RMS.
set -uo pipefail
cd "$(dirname "$0")/.."
PINNA=$PWD/target/release/pinna
OUT=$1; SEEDS=$2
fit() { # DIR NAME FLAGS...
  local D=$1 N=$2; shift 2
  [ -s $D/extra-$N.json ] && return
  /usr/bin/time -f "%e %M" -o $D/time-extra-$N.txt $PINNA fit --ct $D/ph/ct.h5 \
    --observations $D/ph/observations.csv --calibration $D/ph/calibration.json \
    --correspondence $D/ph/correspondence.csv --truth $D/ph/truth.h5 \
    --antitragus-top-mm 5 --out $D/fit-extra-$N --quiet --json "$@" > $D/extra-$N.json.tmp \
    && mv $D/extra-$N.json.tmp $D/extra-$N.json || echo "FAIL $D $N" >&2
  rm -rf $D/fit-extra-$N
}
for s in $SEEDS; do
  D=$OUT/0.3/$s/1
  fit $D range-1e-2-1e5 --theta auto --theta-range 1e-2,1e5
  fit $D range-1e-4-1e7 --theta auto --theta-range 1e-4,1e7
  fit $D span-maximum --theta auto --threshold-span maximum
  D=$OUT/0.25/$s/1
  fit $D dot-joint --theta joint --registration weighted --landmark-footprint dot
  fit $D dot-upre --theta upre --registration weighted --landmark-footprint dot
done
python3 - "$OUT" "$SEEDS" <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2].split()
def frames(p):
    try: return json.load(open(p))["frames"]
    except Exception: return None
def t(p):
    try: return open(p).read().split()[0]
    except Exception: return "?"
print("| h mm | seed | run | θ per instant | truth RMS mm per instant | mean mm | wall s |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for s in seeds:
    for h, runs in [("0.3", [("auto-kabsch", "auto, 1e-3…1e6 (default)"), ("extra-range-1e-2-1e5", "auto, 1e-2…1e5"), ("extra-range-1e-4-1e7", "auto, 1e-4…1e7"), ("extra-span-maximum", "auto, span to the maximum")]),
                    ("0.25", [("joint-weighted", "joint, element"), ("extra-dot-joint", "joint, dot"), ("upre-weighted", "upre, element"), ("extra-dot-upre", "upre, dot")])]:
        for f, name in runs:
            D = f"{out}/{h}/{s}/1"
            fr = frames(f"{D}/{f}.json")
            if fr is None: print(f"| {h} | {s} | {name} | failed | | | |"); continue
            th = " ".join(f"{x['theta']:.3g}" for x in fr)
            tr = " ".join(f"{x['truth_rms_m']*1e3:.2f}" for x in fr)
            m = sum(x['truth_rms_m'] for x in fr) / len(fr) * 1e3
            print(f"| {h} | {s} | {name} | {th} | {tr} | {m:.3f} | {t(D + '/time-' + f.replace('extra-', 'extra-') + '.txt')} |")
PY
