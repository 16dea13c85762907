#!/usr/bin/env python3
"""Summary of scripts/bench_joint_fit.sh: per (voxel, σ, rule, registration) over seeds.

For every instant of every seed: the rule's truth RMS, the θ sweep's best truth RMS and
the rigid fit's truth RMS (both of the same run: same registration and weights). The
goals of issue 15: truth ≤ 1.25 × best and truth ≤ rigid at every instant, mean truth
RMS over a cycle ≤ 0.4 mm. Prints markdown tables on stdout; with --instants also the
per-instant truth RMS of every run.
"""
import json
import os
import sys


def load(out):
    rows = {}
    for h in sorted(os.listdir(out)):
        hp = os.path.join(out, h)
        if not os.path.isdir(hp):
            continue
        for s in sorted(os.listdir(hp), key=lambda x: int(x) if x.isdigit() else 0):
            for sig in sorted(os.listdir(os.path.join(hp, s))):
                d = os.path.join(hp, s, sig)
                for f in sorted(os.listdir(d)):
                    if not f.endswith(".json"):
                        continue
                    rule, reg = f[:-5].split("-", 1)
                    try:
                        frames = json.load(open(os.path.join(d, f)))["frames"]
                    except Exception:
                        continue
                    t = os.path.join(d, f"time-{rule}-{reg}.txt")
                    wall = float(open(t).read().split()[0]) if os.path.exists(t) else float("nan")
                    rows.setdefault((h, sig, rule, reg), []).append((int(s), frames, wall))
    return rows


def main():
    out = sys.argv[1]
    per_instant = "--instants" in sys.argv
    rows = load(out)
    print("| voxel mm | σ px | rule | registration | seeds | mean truth RMS mm (cycle means: min–max) | worst instant mm | instants ≤ 1.25× best | instants ≤ rigid | cycles with mean ≤ 0.4 mm | mean best mm | mean rigid mm | rigid chosen | joint s (mean, max) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for (h, sig, rule, reg), runs in sorted(rows.items()):
        means, worst, within, below, n, good = [], 0.0, 0, 0, 0, 0
        bests, rigids, rigid_chosen, joint_s = [], [], 0, []
        for seed, frames, wall in runs:
            c = [f["truth_rms_m"] * 1e3 for f in frames if f.get("truth_rms_m") is not None]
            b = [f["best_truth_rms_m"] * 1e3 for f in frames if f.get("truth_rms_m") is not None]
            r = [f["rigid_truth_rms_m"] * 1e3 for f in frames if f.get("truth_rms_m") is not None]
            means.append(sum(c) / len(c))
            good += means[-1] <= 0.4
            bests.append(sum(b) / len(b))
            rigids.append(sum(r) / len(r))
            worst = max(worst, max(c))
            within += sum(1 for x, y in zip(c, b) if x <= 1.25 * y)
            # 1 µm slack: the rigid choice reproduces the rigid fit to rounding
            below += sum(1 for x, y in zip(c, r) if x <= y + 1e-3)
            rigid_chosen += sum(1 for f in frames if f.get("rigid"))
            n += len(c)
            j = next((f["joint"] for f in frames if f.get("joint")), None)
            if j:
                joint_s.append(j["seconds"])
        js = f"{sum(joint_s)/len(joint_s):.2f}, {max(joint_s):.2f}" if joint_s else "–"
        print(f"| {h} | {sig} | {rule} | {reg} | {len(runs)} | {sum(means)/len(means):.3f} ({min(means):.3f}–{max(means):.3f}) | {worst:.3f} | {within}/{n} | {below}/{n} | {good}/{len(runs)} | {sum(bests)/len(bests):.3f} | {sum(rigids)/len(rigids):.3f} | {rigid_chosen}/{n} | {js} |")
    if per_instant:
        print()
        print("| voxel mm | σ px | rule | registration | seed | truth RMS mm per instant (R = rigid chosen) | best | rigid |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for (h, sig, rule, reg), runs in sorted(rows.items()):
            for seed, frames, _ in runs:
                c = " ".join(f"{f['truth_rms_m']*1e3:.2f}{'R' if f.get('rigid') else ''}" for f in frames)
                b = " ".join(f"{f['best_truth_rms_m']*1e3:.2f}" for f in frames)
                r = " ".join(f"{f['rigid_truth_rms_m']*1e3:.2f}" for f in frames)
                print(f"| {h} | {sig} | {rule} | {reg} | {seed} | {c} | {b} | {r} |")


if __name__ == "__main__":
    main()
