#!/usr/bin/env python3
"""Compares the reference values in this folder with those of ../shared/reference beside
the workspace (or $PINNA_SHARED_DIR/reference), where that folder exists: for every file
present in both, the largest absolute and relative difference over all numbers (the
`source`, `generated` and `note` entries are skipped). Exits 1 when a difference exceeds
the file's tolerance, or when a file's structure differs.

Usage: python3 check_against_shared.py [SHARED_REFERENCE_DIR] [--regenerate]
  --regenerate  first runs each producing script into a temporary folder and compares
                those fresh values too (against the committed files here).
"""
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
# file -> (producing script, absolute tolerance)
FILES = {
    "farfield_directivity.json": ("farfield_directivity.py", 1e-6),  # printed to 1e-6 dB
    "ks_2samp.json": ("ks_2samp.py", 1e-12),
    "stereo_opencv.json": ("stereo_opencv.py", 1e-9),
}
SKIP = {"source", "generated", "note", "about"}


def walk(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        keys = (set(a) | set(b)) - SKIP
        for k in sorted(keys):
            if k not in a or k not in b:
                raise ValueError(f"{path}/{k}: present in only one file")
            walk(a[k], b[k], f"{path}/{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise ValueError(f"{path}: lengths {len(a)} vs {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        d = abs(a - b)
        r = d / abs(b) if b != 0 else (0.0 if d == 0 else float("inf"))
        if d > out["abs"][0]:
            out["abs"] = (d, path)
        if r > out["rel"][0]:
            out["rel"] = (r, path)
    elif a != b:
        raise ValueError(f"{path}: {a!r} vs {b!r}")


def compare(mine, theirs):
    out = {"abs": (0.0, ""), "rel": (0.0, "")}
    walk(json.loads(mine.read_text()), json.loads(theirs.read_text()), "", out)
    return out


def report(label, name, out, tol):
    ok = out["abs"][0] <= tol
    print(
        f"{label} {name}: max |diff| {out['abs'][0]:.3e} at {out['abs'][1] or '-'}, "
        f"max rel {out['rel'][0]:.3e} at {out['rel'][1] or '-'} "
        f"(tolerance {tol:g}) {'ok' if ok else 'FAIL'}"
    )
    return ok


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    regenerate = "--regenerate" in sys.argv[1:]
    if args:
        shared = Path(args[0])
    elif os.environ.get("PINNA_SHARED_DIR"):
        shared = Path(os.environ["PINNA_SHARED_DIR"]) / "reference"
    else:
        shared = HERE.parent.parent.parent / "shared" / "reference"
    ok = True
    if regenerate:
        with tempfile.TemporaryDirectory() as tmp:
            for name, (script, tol) in FILES.items():
                fresh = Path(tmp) / name
                subprocess.run([sys.executable, str(HERE / script), str(fresh)], check=True)
                ok &= report("regenerated vs committed", name, compare(fresh, HERE / name), tol)
    if shared.is_dir():
        for name, (_, tol) in FILES.items():
            if (shared / name).exists():
                ok &= report(f"committed vs {shared}", name, compare(HERE / name, shared / name), tol)
            else:
                print(f"{shared / name}: absent, not compared")
    else:
        print(f"{shared}: absent, nothing to compare against")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
