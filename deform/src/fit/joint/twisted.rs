//! The evidence at points of the search that differ from the current best in one α_t
//! only: a twisted block factorisation, one Cholesky factor per evaluation.
//!
//! Eliminating (E2) of [`super::evidence`] forwards up to t − 1 and backwards down to
//! t + 1 leaves one block at t:
//!
//! ```text
//! S_t^× = M̃_tt(α_t) − diag(c) F_{t−1}⁻¹ diag(c) − diag(c) B_{t+1}⁻¹ diag(c),
//! r_t^× = b̃_t + c ∘ F_{t−1}⁻¹ r^F_{t−1} + c ∘ B_{t+1}⁻¹ r^B_{t+1},
//! log det M = Σ_{s<t} log det F_s + Σ_{s>t} log det B_s + log det S_t^×,
//! bᵀM⁻¹b   = Σ_{s<t} r^FᵀF⁻¹r^F  + Σ_{s>t} r^BᵀB⁻¹r^B  + r_t^×ᵀ (S_t^×)⁻¹ r_t^×          (T1)
//! ```
//!
//! with F the forward and B the backward pivots. Neither F_{s<t} nor B_{s>t} reads α_t,
//! so a coordinate step in α_t costs one m × m Cholesky factor instead of T factors and
//! inverses. The pivots belong to the search's current best point; when the best moves
//! in α_t only, the forward pivots from t on and the backward ones up to t are dropped
//! and rebuilt when next read; any other move drops them all (the forward pivots of a
//! full evaluation at the new best are kept). Every value is computed from the same
//! inputs in a fixed order, so the search's path does not depend on anything but the
//! data; (T1) and (E2) agree to rounding, far below `JointParams::min_gain`.

use super::evidence::{Hyper, Pivot, Problem};
use crate::error::Result;

/// The search's coordinates → (α_t, β, η).
pub(super) type Values<'a> = &'a (dyn Fn(&[f64]) -> (Vec<f64>, f64, f64) + Sync);

/// Evaluations of (J3) for the search, with the pivots of its current best point.
pub(super) struct Evaluator<'a> {
    problem: &'a Problem,
    /// Search coordinates → (α_t, β, η).
    values: Values<'a>,
    /// The point the pivots belong to.
    base: Option<Vec<f64>>,
    forward: Vec<Option<Pivot>>,
    backward: Vec<Option<Pivot>>,
    /// The last full evaluation: its point and forward pivots.
    last_full: Option<(Vec<f64>, Vec<Pivot>)>,
    /// Steps in one α_t by (T1); `false`: every point by the forward elimination.
    twisted: bool,
    /// Evaluations of (J3) made.
    pub evaluations: usize,
}

/// The one α index in which `p` and `q` differ, if they differ in exactly one and it is
/// an α (`k < t_n`).
fn one_alpha(p: &[f64], q: &[f64], t_n: usize) -> Option<usize> {
    let mut diff = (0..p.len()).filter(|&k| p[k] != q[k]);
    match (diff.next(), diff.next()) {
        (Some(k), None) if k < t_n => Some(k),
        _ => None,
    }
}

impl<'a> Evaluator<'a> {
    pub fn new(problem: &'a Problem, values: Values<'a>, twisted: bool) -> Evaluator<'a> {
        let t_n = problem.instants();
        Evaluator {
            problem,
            values,
            base: None,
            forward: (0..t_n).map(|_| None).collect(),
            backward: (0..t_n).map(|_| None).collect(),
            last_full: None,
            twisted,
            evaluations: 0,
        }
    }

    /// Makes `best` the point the pivots belong to.
    fn rebase(&mut self, best: &[f64]) {
        if self.base.as_deref() == Some(best) {
            return;
        }
        let t_n = self.problem.instants();
        let moved = self.base.as_deref().and_then(|b| one_alpha(b, best, t_n));
        match (moved, self.last_full.take()) {
            (_, Some((p, pivots))) if p == best => {
                self.forward = pivots.into_iter().map(Some).collect();
                self.backward.iter_mut().for_each(|b| *b = None);
            }
            (Some(k), full) => {
                self.last_full = full;
                self.forward[k..].iter_mut().for_each(|f| *f = None);
                self.backward[..=k].iter_mut().for_each(|b| *b = None);
            }
            (None, full) => {
                self.last_full = full;
                self.forward.iter_mut().for_each(|f| *f = None);
                self.backward.iter_mut().for_each(|b| *b = None);
            }
        }
        self.base = Some(best.to_vec());
    }

    /// log Z at `p`; `best` is the search's current best point.
    pub fn eval(&mut self, p: &[f64], best: &[f64]) -> Result<f64> {
        self.evaluations += 1;
        let t_n = self.problem.instants();
        if self.twisted && t_n > 1 {
            if let Some(k) = one_alpha(best, p, t_n) {
                self.rebase(best);
                return self.twisted(k, p);
            }
        }
        let (z, pivots) = self.full(p)?;
        self.last_full = Some((p.to_vec(), pivots));
        Ok(z)
    }

    /// log Z at each of `points` by the forward elimination, the points evaluated in
    /// parallel. Each value is a pure function of its point (sequential kernels, fixed
    /// order), so they are bit for bit those of [`Evaluator::eval`] called on the points
    /// in order, and the pivots kept are the last point's, as they would be then. For
    /// points that differ from the current best in more than one α_t (a grid), where
    /// `eval` also eliminates forwards.
    pub fn eval_full_many(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>> {
        use rayon::prelude::*;
        let last = points.len().saturating_sub(1);
        let this = &*self;
        let values: Vec<(f64, Option<Vec<Pivot>>)> = points
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let (z, pivots) = this.full(p)?;
                Ok((z, (i == last).then_some(pivots)))
            })
            .collect::<Result<_>>()?;
        self.evaluations += points.len();
        let mut zs = Vec::with_capacity(values.len());
        for (p, (z, pivots)) in points.iter().zip(values) {
            if let Some(pivots) = pivots {
                self.last_full = Some((p.clone(), pivots));
            }
            zs.push(z);
        }
        Ok(zs)
    }

    /// log Z at `p` and the forward pivots of (E2).
    fn full(&self, p: &[f64]) -> Result<(f64, Vec<Pivot>)> {
        let (alphas, beta, eta) = (self.values)(p);
        let h = Hyper {
            alphas: &alphas,
            beta,
            eta,
        };
        let pivots = self.problem.forward(h, false)?;
        let log_det = pivots.iter().map(|q| q.log_det).sum::<f64>();
        let quad = pivots.iter().map(|q| q.quad).sum::<f64>();
        Ok((self.problem.log_z(h, log_det, quad), pivots))
    }

    /// (T1) at `p`, which differs from the base only in α_k.
    fn twisted(&mut self, k: usize, p: &[f64]) -> Result<f64> {
        let problem = self.problem;
        let t_n = problem.instants();
        let base = self.base.clone().expect("rebased");
        let (base_alphas, beta, eta) = (self.values)(&base);
        let hb = Hyper {
            alphas: &base_alphas,
            beta,
            eta,
        };
        let c = problem.coupling(hb);
        for s in 0..k {
            if self.forward[s].is_none() {
                let prev: Vec<&Pivot> = if s > 0 {
                    vec![self.forward[s - 1].as_ref().expect("built in order")]
                } else {
                    Vec::new()
                };
                let piv = problem.pivot(s, hb, &c, &prev, true)?;
                self.forward[s] = Some(piv);
            }
        }
        for s in (k + 1..t_n).rev() {
            if self.backward[s].is_none() {
                let prev: Vec<&Pivot> = if s + 1 < t_n {
                    vec![self.backward[s + 1].as_ref().expect("built in order")]
                } else {
                    Vec::new()
                };
                let piv = problem.pivot(s, hb, &c, &prev, true)?;
                self.backward[s] = Some(piv);
            }
        }
        let (alphas, _, _) = (self.values)(p);
        let h = Hyper {
            alphas: &alphas,
            beta,
            eta,
        };
        let mut neighbours: Vec<&Pivot> = Vec::with_capacity(2);
        if k > 0 {
            neighbours.push(self.forward[k - 1].as_ref().expect("built"));
        }
        if k + 1 < t_n {
            neighbours.push(self.backward[k + 1].as_ref().expect("built"));
        }
        let centre = problem.pivot(k, h, &c, &neighbours, false)?;
        let (mut log_det, mut quad) = (0.0, 0.0);
        for f in self.forward[..k].iter().flatten() {
            log_det += f.log_det;
            quad += f.quad;
        }
        log_det += centre.log_det;
        quad += centre.quad;
        for b in self.backward[k + 1..].iter().flatten() {
            log_det += b.log_det;
            quad += b.quad;
        }
        Ok(problem.log_z(h, log_det, quad))
    }
}
