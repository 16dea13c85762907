#!/usr/bin/env python3
"""Regenerates ks_2samp.json: scipy.stats.ks_2samp (alternative='two-sided') with
method='exact', 'asymp' and 'auto' on the samples of inputs/ks_2samp_samples.json.

Usage: python3 ks_2samp.py [OUT.json]   (default: beside this script)
"""
import json
import sys
from pathlib import Path

import numpy as np
import scipy
from scipy import stats

import provenance

HERE = Path(__file__).resolve().parent


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "ks_2samp.json"
    samples = json.loads((HERE / "inputs" / "ks_2samp_samples.json").read_text())["cases"]
    cases = []
    for s in samples:
        a, b = np.asarray(s["a"], float), np.asarray(s["b"], float)
        c = {"a": s["a"], "b": s["b"]}
        for method in ("exact", "asymp", "auto"):
            r = stats.ks_2samp(a, b, alternative="two-sided", method=method)
            c[method] = {"statistic": float(r.statistic), "pvalue": float(r.pvalue)}
        cases.append(c)
    doc = {
        "source": "scipy.stats.ks_2samp, alternative='two-sided' (validation/reference/ks_2samp.py)",
        "generated": provenance.generated(
            "ks_2samp.py", {"numpy": np.__version__, "scipy": scipy.__version__}
        ),
        "cases": cases,
    }
    provenance.write(out, doc)


if __name__ == "__main__":
    main()
