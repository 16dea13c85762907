#!/usr/bin/env bash
# Local `pinna batch run` + `collect` against the same plan under the single-node Slurm
# of scripts/slurm_local.sh (BENCHMARKS.md, "Batch under Slurm"). The plan is the
# end-to-end test's: 3 phantom individuals (bending amplitudes 0.5, 0.75, 1) × 2 cycles
# (0.4 mm, 3 instants of which the middle one is observed and the fit's reference frame,
# 60 and 80 kHz at 4 nodes/λ, 30° directions). Usage: scripts/bench_slurm.sh [SHARDS [CPUS]]
# (default 2 shards of 1 CPU). Needs target/release/pinna.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
P=$root/target/release/pinna
shards=${1:-2}
cpus=${2:-1}
work=$(mktemp -d /tmp/pinna-bench-slurm.XXXXXX)
trap '"$root"/scripts/slurm_local.sh stop "$work/cluster" || true; rm -rf "$work"' EXIT
mkdir -p "$work/data"
cd "$work/data"
{
  printf '[fit]\nantitragus_top_mm = 5.0\ntheta_count = 24\nreference_frame = 1\n[acoustics]\nfrequencies_khz = [60, 80]\n'
  printf 'nodes_per_wavelength = 4\ndirection_step_deg = 30\n[output]\ndir = "out"\n'
} >batch.toml
scales=(- 0.5 0.75 1) # bending amplitude of individual (seed) 1, 2, 3
for s in 1 2 3; do
  for c in 1 2; do
    "$P" phantom --voxel-mm 0.4 --seed $s --noise-px $c --instants 3 \
      --deformation-scale "${scales[$s]}" --out bat$s/c$c >/dev/null
    awk -F, 'NR == 1 || $1 == 1' bat$s/c$c/observations.csv >bat$s/c$c/obs1.csv
    cat >>batch.toml <<EOF
[[cycle]]
individual = "bat$s"
name = "c$c"
[cycle.input]
ct = "bat$s/c1/ct.h5"
calibration = "bat$s/c$c/calibration.json"
observations = "bat$s/c$c/obs1.csv"
correspondence = "bat$s/c$c/correspondence.csv"
ear_canal_mm = [0.0, 0.0, 2.0]
EOF
  done
done
cp -r "$work/data" "$work/local"
cp -r "$work/data" "$work/slurm"

cd "$work/local"
t0=$(date +%s.%N)
RAYON_NUM_THREADS=2 "$P" batch run --config batch.toml --quiet 2>/dev/null
"$P" batch collect --config batch.toml --quiet >/dev/null
t1=$(date +%s.%N)
echo "local (2 threads): $(echo "$t1 - $t0" | bc) s"

"$root/scripts/slurm_local.sh" start "$work/cluster" >/dev/null
export SLURM_CONF=$work/cluster/slurm.conf
cd "$work/slurm"
"$P" batch slurm --config batch.toml --shards "$shards" --cpus "$cpus" --output batch.sbatch
t0=$(date +%s.%N)
PINNA=$P sbatch --parsable batch.sbatch >/dev/null
sleep 1
while [ -n "$(squeue -h)" ]; do sleep 0.5; done
t1=$(date +%s.%N)
echo "slurm ($shards shards × $cpus CPU, submit → collect done): $(echo "$t1 - $t0" | bc) s"
cmp out/batch_summary.json "$work/local/out/batch_summary.json" && echo "batch_summary.json: identical"
uptime
