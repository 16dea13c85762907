#!/usr/bin/env bash
# Issue 4 benchmark: θ selection on the phantom, all instants, both measures and both
# weightings, scored against the ground truth with `pinna fit --truth`.
# Usage: scripts/bench_theta_selection.sh [VOXEL_MM=0.25] [OUT=/tmp/pinna-theta] [NOISE_PX=1]
# MEASURES (default "energy curvature") picks the smoothness measures to run.
# Prints a markdown table (chosen θ, RMS to landmarks, truth RMS/max, best θ and its
# truth RMS, per frame) and the wall time and peak memory of each fit.
set -euo pipefail
cd "$(dirname "$0")/.."
VOXEL=${1:-0.25}
OUT=${2:-/tmp/pinna-theta}
NOISE=${3:-1}
MEASURES=${MEASURES:-energy curvature}
cargo build --release -p pinna >&2
PINNA=target/release/pinna
rm -rf "$OUT"; mkdir -p "$OUT"
$PINNA phantom --voxel-mm "$VOXEL" --noise-px "$NOISE" --out "$OUT/ph" --json > "$OUT/phantom.json"
for measure in $MEASURES; do
  for weighting in identity covariance; do
    /usr/bin/time -f "%e %M" -o "$OUT/time-$measure-$weighting.txt" \
      $PINNA fit --ct "$OUT/ph/ct.h5" --observations "$OUT/ph/observations.csv" \
        --calibration "$OUT/ph/calibration.json" --correspondence "$OUT/ph/correspondence.csv" \
        --truth "$OUT/ph/truth.h5" --antitragus-top-mm 5 --measure $measure --weighting $weighting \
        --out "$OUT/fit-$measure-$weighting" --quiet --json > "$OUT/fit-$measure-$weighting.json"
  done
done
python3 - "$OUT" "$VOXEL" "$NOISE" "$MEASURES" <<'PY'
import json, sys
out, voxel, noise, measures = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4].split()
print(f"θ selection on the {voxel} mm phantom (σ = {noise} px), chosen vs best θ of the sweep:\n")
print("| measure | weighting | frame | chosen θ | RMS to landmarks mm | truth RMS mm | truth max mm | best θ | best truth RMS mm | chosen / best |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
summary = []
for m in measures:
    for w in ["identity", "covariance"]:
        frames = json.load(open(f"{out}/fit-{m}-{w}.json"))["frames"]
        t, mem = open(f"{out}/time-{m}-{w}.txt").read().split()
        ratios = []
        for f in frames:
            r = f["truth_rms_m"] / max(f["best_truth_rms_m"], 1e-12)
            ratios.append(r)
            print(f"| {m} | {w} | {f['frame']} | {f['theta']:.3g} | {1e3*f['rms_landmarks_m']:.3f} | {1e3*f['truth_rms_m']:.3f} | {1e3*f['truth_max_m']:.3f} | {f['best_theta']:.3g} | {1e3*f['best_truth_rms_m']:.3f} | {r:.2f} |")
        chosen = [f["truth_rms_m"] for f in frames]
        best = [f["best_truth_rms_m"] for f in frames]
        build = sum(f.get("build_seconds", float("nan")) for f in frames)
        select = sum(f.get("selection_seconds", float("nan")) for f in frames)
        summary.append((m, w, 1e3*sum(chosen)/len(chosen), 1e3*max(chosen), 1e3*sum(best)/len(best),
                        sum(1 for r in ratios if r <= 1.5), len(ratios), float(t), int(mem)/1024, build, select))
print("\n| measure | weighting | mean chosen truth RMS mm | worst chosen mm | mean best mm | frames within 1.5× of best | wall s | landmark-space builds s (9 frames) | θ sweeps + selection s (9 frames) | peak MB |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for s in summary:
    print(f"| {s[0]} | {s[1]} | {s[2]:.3f} | {s[3]:.3f} | {s[4]:.3f} | {s[5]}/{s[6]} | {s[7]:.1f} | {s[9]:.1f} | {s[10]:.1f} | {s[8]:.0f} |")
PY
