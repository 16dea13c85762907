#!/usr/bin/env bash
# Issue 15 benchmark: every θ rule and the joint fit on phantoms over seeds, voxel sizes
# and pixel noise, scored against the truth by `pinna fit --truth`.
#
# Usage: scripts/bench_joint_fit.sh OUT "SEEDS" "VOXELS_MM" "SIGMAS_PX" "RUNS"
#   RUNS: space-separated RULE:REGISTRATION pairs, e.g. "auto:kabsch joint:weighted".
# Every phantom is `pinna phantom --voxel-mm H --seed S --noise-px σ` and every fit uses
# `--pixel-sigma-px σ --antitragus-top-mm 5` (the plane sweep finds no antitragus on
# 0.3 mm phantoms), the energy measure and identity weights (the defaults). Writes
# OUT/<h>/<seed>/<σ>/<rule>-<registration>.json and prints the per-instant table
# (markdown) on stdout; scripts/bench_joint_fit_summary.py summarises it.
set -uo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p pinna >&2
PINNA=$PWD/target/release/pinna
OUT=$1; SEEDS=$2; VOXELS=$3; SIGMAS=$4; RUNS=$5
mkdir -p "$OUT"
for h in $VOXELS; do for s in $SEEDS; do for sig in $SIGMAS; do
  D=$OUT/$h/$s/$sig; mkdir -p $D
  [ -f $D/ph/truth.h5 ] || $PINNA phantom --voxel-mm $h --seed $s --noise-px $sig --out $D/ph --json > /dev/null || { echo "FAIL phantom $h $s $sig" >&2; continue; }
  for run in $RUNS; do
    rule=${run%%:*}; reg=${run##*:}
    [ -s $D/$rule-$reg.json ] && continue
    rm -rf $D/fit-$rule-$reg
    /usr/bin/time -f "%e %M" -o $D/time-$rule-$reg.txt $PINNA fit --ct $D/ph/ct.h5 \
      --observations $D/ph/observations.csv --calibration $D/ph/calibration.json \
      --correspondence $D/ph/correspondence.csv --truth $D/ph/truth.h5 \
      --antitragus-top-mm 5 --pixel-sigma-px $sig --theta $rule --registration $reg \
      --out $D/fit-$rule-$reg --quiet --json > $D/$rule-$reg.json.tmp \
      && mv $D/$rule-$reg.json.tmp $D/$rule-$reg.json || echo "FAIL fit $h $s $sig $rule $reg" >&2
    rm -rf $D/fit-$rule-$reg
  done
done; done; done
python3 scripts/bench_joint_fit_summary.py "$OUT"
