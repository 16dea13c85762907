#!/usr/bin/env bash
# Issue 15: `pinna phantom` for seeds 1..N at each voxel size; prints how many built.
# Usage: scripts/bench_phantom_seeds.sh OUT N "VOXELS_MM"
set -uo pipefail
cd "$(dirname "$0")/.."
PINNA=$PWD/target/release/pinna
OUT=$1; N=$2; VOXELS=$3
for h in $VOXELS; do
  ok=0; fail=""
  start=$(date +%s.%N)
  for s in $(seq 1 $N); do
    if $PINNA phantom --voxel-mm $h --seed $s --out $OUT/ph-$h-$s --json > /dev/null 2> $OUT/err-$h-$s.txt; then
      ok=$((ok + 1))
    else
      fail="$fail $s"
    fi
    rm -rf $OUT/ph-$h-$s
  done
  end=$(date +%s.%N)
  echo "| $h | $ok/$N | ${fail:-none} | $(echo "($end - $start) / $N" | bc -l | cut -c1-4) |"
done
