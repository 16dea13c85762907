#!/usr/bin/env bash
# Timed comparison for BENCHMARKS.md: pinna (release, RAYON_NUM_THREADS=2) and the NGSolve
# peer (2 threads, PARDISO), one after the other, 3 runs each; JSON lines to $OUT.
# Needs target/release/pinna (cargo build --release -p pinna) and setup.sh done.
cd "$(dirname "$0")/../../.."
P=validation/peers/ngsolve/sphere_monopole.py
OUT=${OUT:-/tmp/ngsolve_peer_timed.jsonl}
T=$(mktemp -d)
: > $OUT
export RAYON_NUM_THREADS=2
for ka in 6 10; do
  for i in 1 2 3; do
    echo "# $(date -u +%T) load $(cut -d' ' -f1-3 /proc/loadavg) pinna ka $ka run $i" >> $OUT
    s=$(date +%s.%N)
    target/release/pinna validate baffle --case sphere-monopole --ka $ka --json > $T/p.json
    e=$(date +%s.%N)
    python3 - "$s" "$e" "$T/p.json" >> $OUT <<'PY'
import json, sys
d = json.load(open(sys.argv[3]))
a, f = d['analytic_db'], d['fem_db']
mx = max(abs(x - y) for x, y in zip(a, f) if x > -20)
print(json.dumps({'tool': 'pinna', 'ka': d['ka'], 'unknowns': d['unknowns'], 'iterations': d['iterations'],
  'rms_db_error': d['rms_db_error'], 'max_db_error': mx, 'seconds': d['seconds'],
  'wall_s': float(sys.argv[2]) - float(sys.argv[1])}))
PY
  done
done
while read -r ka order hpl; do
  for i in 1 2 3; do
    echo "# $(date -u +%T) load $(cut -d' ' -f1-3 /proc/loadavg) ngsolve ka $ka p $order h $hpl run $i" >> $OUT
    s=$(date +%s.%N)
    python3 $P --ka $ka --order $order --h-per-lambda $hpl --threads 2 > $T/n.json
    e=$(date +%s.%N)
    python3 -c "import json,sys; d=json.load(open(sys.argv[3])); d['wall_s']=float(sys.argv[2])-float(sys.argv[1]); print(json.dumps(d))" "$s" "$e" "$T/n.json" >> $OUT
  done
done <<CFG
6 2 6
6 2 7
6 3 2
10 2 4
10 3 2
CFG
echo "# done $(date -u +%T)" >> $OUT
