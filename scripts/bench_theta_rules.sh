#!/usr/bin/env bash
# Issue 4 benchmark: the three θ rules (auto = thesis 25 % rule, discrepancy, upre) on a
# phantom with ground truth, energy measure, both weightings; scored by `pinna fit --truth`.
# Usage: scripts/bench_theta_rules.sh PHANTOM_DIR OUT [extra pinna fit flags...]
# (PHANTOM_DIR from `pinna phantom --out PHANTOM_DIR`). Prints a markdown summary on
# stdout and the per-frame θ / truth RMS / best truth RMS on stderr.
set -uo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p pinna >&2
PINNA=$PWD/target/release/pinna
PH=$1; OUT=$2; shift 2; mkdir -p "$OUT"
for w in identity covariance; do for rule in auto discrepancy upre; do
  rm -rf $OUT/fit-$w-$rule
  /usr/bin/time -f "%e %M" -o $OUT/time-$w-$rule.txt $PINNA fit --ct $PH/ct.h5 --observations $PH/observations.csv --calibration $PH/calibration.json --correspondence $PH/correspondence.csv --truth $PH/truth.h5 --antitragus-top-mm 5 --measure energy --weighting $w --theta $rule --out $OUT/fit-$w-$rule --quiet --json "$@" > $OUT/fit-$w-$rule.json || echo FAIL $w $rule
done; done
python3 - $OUT <<'PY'
import json,sys
out=sys.argv[1]
print("| weighting | rule | mean chosen truth RMS mm | worst mm | mean best mm | within 1.5× of best | wall s |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for w in ["identity","covariance"]:
  for r in ["auto","discrepancy","upre"]:
    try: fr=json.load(open(f"{out}/fit-{w}-{r}.json"))["frames"]
    except Exception as e: print(w,r,"failed"); continue
    t=open(f"{out}/time-{w}-{r}.txt").read().split()[0]
    c=[f["truth_rms_m"]*1e3 for f in fr]; b=[f["best_truth_rms_m"]*1e3 for f in fr]
    k=sum(1 for x,y in zip(c,b) if x<=1.5*y)
    print(f"| {w} | {r} | {sum(c)/len(c):.3f} | {max(c):.3f} | {sum(b)/len(b):.3f} | {k}/{len(c)} | {t} |")
    print("   per frame θ:", " ".join(f"{f['theta']:.3g}" for f in fr), "| truth:", " ".join(f"{x:.3f}" for x in c), "| best:", " ".join(f"{x:.3f}" for x in b), file=sys.stderr)
PY
