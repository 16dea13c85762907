#!/usr/bin/env bash
# Issue 14's speed goal on the analytic case, with the boundary the product uses for a
# monopole (cut cells): pinna against NGSolve p = 3 on the rigid sphere with a monopole
# at r0 = R0·a, one tool after the other in the same run, RUNS runs each (medians in the
# table). pinna: acoustics/examples/cutcell_stl on the icosphere STL
# (validation/compare/sphere_series_check.py, 80 kHz) at P nodes/λ, 2 threads; NGSolve:
# sphere_monopole.py --param R0 --order p --h-per-lambda N --threads 2 (PARDISO).
# Time: the wall seconds of each whole command (pinna: cut geometry, setup, IDR(4),
# far field; NGSolve: import, mesh, assembly, factor and solve, far field). Error: RMS dB
# over polar angle where the exact gain is > −20 dB (both tools' measure).
# Usage: validation/peers/ngsolve/compare_cutcell.sh OUT "KA ..." "PPW ..." "p:N ..." [R0=1.5] [RUNS=3]
# Needs: cargo build --release -p acoustics --example cutcell_stl; bash validation/peers/ngsolve/setup.sh
set -euo pipefail
out=$1; kas=$2; ppws=$3; ngs=$4; r0=${5:-1.5}; runs=${6:-3}
here=$(cd "$(dirname "$0")/../../.." && pwd)
bin=$here/target/release/examples/cutcell_stl
chk=$here/validation/compare/sphere_series_check.py
ngpy=$here/validation/peers/ngsolve/sphere_monopole.py
[ -x "$bin" ] || { echo "compare_cutcell.sh: build $bin first" >&2; exit 1; }
mkdir -p "$out"
log=$out/runs.jsonl
: > "$log"
export RAYON_NUM_THREADS=2
# wall FILE CMD...: runs CMD with stdout to FILE (stderr to FILE.err), prints its wall seconds
wall() { local o=$1 s e; shift; s=$(date +%s.%N); "$@" > "$o" 2> "$o.err"; e=$(date +%s.%N); python3 -c "print(f'{$e - $s:.3f}')"; }
for ka in $kas; do
  stl=$out/sphere_ka$ka.stl
  src=$(python3 "$chk" stl --ka "$ka" --r0 "$r0" --out "$stl")
  for i in $(seq "$runs"); do
    for p in $ppws; do
      j=$out/pinna_ka${ka}_p${p}_$i.json
      w=$(wall "$j.log" env OUT="$j" "$bin" "$stl" "$src" 80000 "$p")
      python3 "$chk" check --ka "$ka" --r0 "$r0" --fem "$j" | python3 -c "
import json, sys
m = json.load(sys.stdin)
print(json.dumps({'tool': 'pinna', 'ka': $ka, 'resolution': 'Q1 cut cells, $p nodes/λ', 'size': m['unknowns'],
  'rms_db': m['rms_db_polar'], 'max_db': m['max_db'], 'wall_s': $w, 'load': open('/proc/loadavg').read().split()[0]}))" >> "$log"
    done
    for pn in $ngs; do
      o=${pn%%:*}; n=${pn##*:}
      j=$out/ngsolve_ka${ka}_p${o}_h${n}_$i.json
      w=$(wall "$j" python3 "$ngpy" --ka "$ka" --param "$r0" --order "$o" --h-per-lambda "$n" --threads 2)
      python3 -c "
import json
d = json.load(open('$j'))
print(json.dumps({'tool': 'ngsolve', 'ka': $ka, 'resolution': 'p = $o, λ/$n', 'size': d['dofs'],
  'rms_db': d['rms_db_error'], 'max_db': d['max_db_error'], 'wall_s': $w, 'load': open('/proc/loadavg').read().split()[0]}))" >> "$log"
    done
  done
done
python3 - "$log" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
keys = []
for r in rows:
    k = (r['ka'], r['tool'], r['resolution'])
    if k not in keys:
        keys.append(k)
print("| ka | tool | resolution | unknowns / DOFs | RMS dB (polar) | max dB | wall s (median) | runs |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for k in keys:
    rs = [r for r in rows if (r['ka'], r['tool'], r['resolution']) == k]
    w = statistics.median(r['wall_s'] for r in rs)
    each = ", ".join("%.1f" % r["wall_s"] for r in rs)
    print(f"| {k[0]:g} | {k[1]} | {k[2]} | {rs[0]['size']} | {rs[0]['rms_db']:.3f} | {rs[0]['max_db']:.3f} | {w:.2f} | {each} |")
PY
