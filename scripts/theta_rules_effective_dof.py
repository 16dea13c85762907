#!/usr/bin/env python3
"""Issue 4: the discrepancy rule with the effective-degrees-of-freedom bound
tr Σ − tr(A(θ)Σ) against the classical tr Σ, evaluated offline on the sweeps that
`scripts/bench_theta_rules.sh` stored (sweep grid only, no bisection).
tr(AΣ) is recovered from each record's curve: risk = misfit + 2 tr(AΣ) − tr Σ.
Usage: scripts/theta_rules_effective_dof.py OUT_DIR...  (the bench script's OUT dirs)
"""
import json, sys, numpy as np
tot={}
for ph in sys.argv[1:]:
  for w in ['identity','covariance']:
    res={'plain':[], 'eff1':[], 'best':[]}
    for fr in range(9):
      rec=json.load(open(f"{ph}/fit-{w}-discrepancy/tasks/fit_f{fr:03d}.json"))['record']
      c=rec['curve']; m=rec['landmarks_seen']; noise=rec['noise_rms_m']
      th=np.array(c['thetas']); rms=np.array(c['rms_landmarks_m']); risk=np.array(c['predictive_risk_m2']); tru=np.array(c['truth_rms_m'])*1e3
      mis=m*rms**2; tr=m*noise**2; trA=(risk-mis+tr)/2
      def first(b):
        idx=np.where(mis<=b)[0]; return idx[0] if len(idx) else len(th)-1
      res['plain'].append(tru[first(tr)])
      res['eff1'].append(tru[first(tr-trA)])       # tr Σ − tr(AΣ)
      res['best'].append(tru.min())
    b=np.array(res['best'])
    line=f"{ph.split('/')[-1]:8s} {w:10s} best {b.mean():.3f} "
    for k in ['plain','eff1']:
      a=np.array(res[k]); line+=f"| {k} {a.mean():.3f} {(a<=1.5*b).sum()}/9 "
      tot.setdefault((w,k),[]).extend(zip(a,b))
    print(line)
for (w,k),v in tot.items():
  a=np.array([x for x,_ in v]); b=np.array([y for _,y in v]); print(w,k,f"{a.mean():.3f}", f"{(a<=1.5*b).sum()}/{len(a)}")
