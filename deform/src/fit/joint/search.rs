//! The search for (α_t, β, η) that maximise the evidence (J3)/(J5): a grid in the shared
//! α and β, a grid in η, then coordinate ("compass") searches, first with one α, then
//! over every α_t, β and η (module doc of [`super`]). Steps in one α_t are evaluated by
//! the twisted factorisation of [`super::twisted`], all others by the forward elimination
//! of [`super::evidence`].

use super::evidence::{Hyper, Problem};
use super::twisted::Evaluator;
use super::{data_terms, DataTerms, JointFit, JointFrame, JointParams};
use crate::error::{DeformError, Result};
use crate::fit::FitError;
use faer::Mat;

/// [`fit_cycle`], the search started at `start` (decades, as [`JointFit::decades`]) when
/// given: only the compass search, from a step of `grid_step / 4` (a warm start from a
/// nearby problem, [`super::fit_cycle_moving`]).
pub(super) fn fit_cycle_from(
    g_mat: &[f64],
    c: f64,
    frames: &[JointFrame],
    params: &JointParams,
    start: Option<&[f64]>,
) -> Result<JointFit> {
    search(g_mat, c, frames, params, start, true)
}

/// [`fit_cycle_from`]; `twisted: false` evaluates every point by the forward
/// elimination (the reference of the tests).
pub(super) fn search(
    g_mat: &[f64],
    c: f64,
    frames: &[JointFrame],
    params: &JointParams,
    start: Option<&[f64]>,
    twisted: bool,
) -> Result<JointFit> {
    let m = (g_mat.len() as f64).sqrt() as usize;
    if m * m != g_mat.len() || !m.is_multiple_of(3) || m == 0 {
        return Err(FitError::DimensionMismatch {
            what: "joint fit: landmark stiffness G (3l × 3l)".into(),
            expected: m * m,
            got: g_mat.len(),
        }
        .into());
    }
    let l = m / 3;
    if frames.is_empty() {
        return Err(DeformError::Empty {
            what: "joint fit: the cycle has no instant to fit",
        });
    }
    let [lo, hi] = params.log10_range;
    let out_of_range = |what, value, expected| {
        Err(DeformError::OutOfRange {
            what,
            value,
            expected,
        })
    };
    if !lo.is_finite() {
        return out_of_range("joint fit: log10 range lo", lo, "finite");
    }
    if !(hi.is_finite() && hi > lo) {
        return out_of_range("joint fit: log10 range hi", hi, "finite and > lo");
    }
    if params.grid_step.is_nan() || params.grid_step <= 0.0 {
        return out_of_range("joint fit: grid step", params.grid_step, "> 0");
    }
    if params.tolerance.is_nan() || params.tolerance <= 0.0 {
        return out_of_range("joint fit: tolerance", params.tolerance, "> 0");
    }
    if !(params.min_gain >= 0.0 && params.min_gain.is_finite()) {
        return out_of_range("joint fit: least gain", params.min_gain, "finite and ≥ 0");
    }
    if params.null_dim >= m {
        return Err(DeformError::IndexOutOfBounds {
            what: "joint fit: null space dimension",
            index: params.null_dim,
            len: m,
        });
    }
    let g = Mat::<f64>::from_fn(m, m, |i, j| 0.5 * (g_mat[i * m + j] + g_mat[j * m + i]));
    for (t, f) in frames.iter().enumerate() {
        crate::error::check_strictly_increasing("seen landmark", &f.seen, l)
            .map_err(|e| DeformError::within(format!("joint fit: instant {t}"), e))?;
        if f.seen.len() < 3 {
            return Err(FitError::TooFewLandmarks {
                count: f.seen.len(),
            }
            .into());
        }
        crate::fit::check_displacements(&f.d, f.seen.len())?;
        if f.covariances.len() != f.seen.len() {
            return Err(FitError::DimensionMismatch {
                what: format!("joint fit: instant {t}: covariance blocks"),
                expected: f.seen.len(),
                got: f.covariances.len(),
            }
            .into());
        }
    }
    let DataTerms {
        w,
        b,
        data_energy,
        mean_weight,
    } = data_terms(m, frames)?;
    let g_diag = (0..m).map(|i| g[(i, i)]).sum::<f64>() / m as f64;
    if !(g_diag > 0.0 && g_diag.is_finite()) {
        return Err(FitError::Factorization(format!(
            "joint fit: the landmark stiffness has mean diagonal {g_diag:e}"
        ))
        .into());
    }
    let alpha0 = mean_weight / g_diag;
    let problem = Problem::new(&g, &w, &b, data_energy, params.null_dim, params.par)?;
    let single = frames.len() == 1;
    let t_n = frames.len();
    let eta0 = mean_weight;
    // Parameters in decades: p = [log₁₀(α_0/α₀) … log₁₀(α_{T−1}/α₀), log₁₀(β/α₀),
    // log₁₀(η/η₀)]; a single instant has no steps, so β = η = 0 there.
    let values = |p: &[f64]| -> (Vec<f64>, f64, f64) {
        let alphas = p[..t_n].iter().map(|v| alpha0 * 10f64.powf(*v)).collect();
        if single {
            (alphas, 0.0, 0.0)
        } else {
            (
                alphas,
                alpha0 * 10f64.powf(p[t_n]),
                eta0 * 10f64.powf(p[t_n + 1]),
            )
        }
    };
    let mut eval = Evaluator::new(&problem, &values, twisted);
    let n_p = t_n + 2;
    // Search directions: the shared α (all α_t together), or each α_t; then β and η.
    let shared_dirs: Vec<Vec<usize>> = if single {
        vec![vec![0]]
    } else {
        vec![(0..t_n).collect(), vec![t_n], vec![t_n + 1]]
    };
    let instant_dirs: Vec<Vec<usize>> = if single {
        vec![vec![0]]
    } else {
        (0..n_p).map(|k| vec![k]).collect()
    };
    let (tolerance, lo_hi, max_step) = (params.tolerance, (lo, hi), params.grid_step);
    // A point replaces the best only if it raises (J3) by more than `min_gain`: on ties
    // the point found first stays, whatever the rounding.
    let gain = params.min_gain;
    // Coordinate search with one step per direction: a step that raises (J3) is taken
    // and doubled (at most `grid_step`), one that does not (either sign) is halved; the
    // search stops when every step is below `tolerance`.
    let compass = |eval: &mut Evaluator,
                   best: &mut (f64, Vec<f64>),
                   dirs: &[Vec<usize>],
                   step: f64|
     -> Result<()> {
        let (lo, hi) = lo_hi;
        let mut steps = vec![step; dirs.len()];
        while steps.iter().any(|&h| h >= tolerance) {
            for (dir, h) in dirs.iter().zip(steps.iter_mut()) {
                if *h < tolerance {
                    continue;
                }
                let mut moved = false;
                for sign in [1.0, -1.0] {
                    let mut p = best.1.clone();
                    for &k in dir {
                        p[k] = (p[k] + sign * *h).clamp(lo, hi);
                    }
                    if p == best.1 {
                        continue;
                    }
                    let z = eval.eval(&p, &best.1)?;
                    if z > best.0 + gain {
                        *best = (z, p);
                        moved = true;
                        break;
                    }
                }
                *h = if moved {
                    (2.0 * *h).min(max_step)
                } else {
                    0.5 * *h
                };
            }
        }
        Ok(())
    };
    let steps = ((hi - lo) / params.grid_step).round().max(1.0) as usize;
    let axis: Vec<f64> = (0..=steps)
        .map(|i| lo + (hi - lo) * i as f64 / steps as f64)
        .collect();
    let point = |a: f64, b: f64, e: f64| -> Vec<f64> {
        let mut p = vec![a; n_p];
        p[t_n] = b;
        p[t_n + 1] = e;
        p
    };
    let mut best = (f64::NEG_INFINITY, point(lo, lo, lo));
    match start {
        Some(p0) => {
            // A warm start: compass search from there (per instant if asked).
            let p: Vec<f64> = p0.iter().map(|v| v.clamp(lo, hi)).collect();
            best = (eval.eval(&p, &p)?, p);
            let dirs = if params.per_instant_alpha {
                &instant_dirs
            } else {
                &shared_dirs
            };
            compass(&mut eval, &mut best, dirs, 0.25 * params.grid_step)?;
        }
        None => {
            // 1. Grid over (α, β) at the lowest η; 2. grid over η there; 3. compass
            // search with one α; 4. per instant, a compass search over every α_t.
            // The grids' points do not depend on one another (a point of the η grid
            // differs from the best so far in η only, which it sets), so they are
            // evaluated in parallel and then taken in order, as one by one.
            let beta_axis = if single { &axis[..1] } else { &axis[..] };
            let grid: Vec<Vec<f64>> = axis
                .iter()
                .flat_map(|&a| beta_axis.iter().map(move |&b| point(a, b, lo)))
                .collect();
            let take = |best: &mut (f64, Vec<f64>), points: Vec<Vec<f64>>, zs: Vec<f64>| {
                for (p, z) in points.into_iter().zip(zs) {
                    if z > best.0 + gain {
                        *best = (z, p);
                    }
                }
            };
            let zs = eval.eval_full_many(&grid)?;
            take(&mut best, grid, zs);
            if !single {
                let etas: Vec<Vec<f64>> = axis[1..]
                    .iter()
                    .map(|&e| {
                        let mut p = best.1.clone();
                        p[t_n + 1] = e;
                        p
                    })
                    .collect();
                let zs = eval.eval_full_many(&etas)?;
                take(&mut best, etas, zs);
            }
            compass(&mut eval, &mut best, &shared_dirs, 0.5 * params.grid_step)?;
            if params.per_instant_alpha && !single {
                compass(&mut eval, &mut best, &instant_dirs, 0.25 * params.grid_step)?;
            }
        }
    }
    let evaluations = eval.evaluations;
    let (alphas, beta, eta) = values(&best.1);
    let (log_evidence, y) = problem.solve(Hyper {
        alphas: &alphas,
        beta,
        eta,
    })?;
    let gc: Vec<Vec<f64>> = y
        .iter()
        .map(|y| {
            (0..m)
                .map(|i| (0..m).map(|j| g[(i, j)] * y[j]).sum::<f64>() + c * y[i])
                .collect()
        })
        .collect();
    let edge = 0.5 * params.tolerance;
    let rigid_instants: Vec<bool> = best.1[..t_n].iter().map(|&v| v >= hi - edge).collect();
    let at_end = |v: f64| v <= lo + edge || v >= hi - edge;
    let alpha = (alphas.iter().map(|a| a.ln()).sum::<f64>() / t_n as f64).exp();
    Ok(JointFit {
        alpha,
        alphas,
        beta,
        eta,
        alpha0,
        log_evidence,
        y,
        g: gc,
        rigid: rigid_instants.iter().all(|&r| r),
        rigid_instants,
        at_range_end: (!single && (at_end(best.1[t_n]) || at_end(best.1[t_n + 1])))
            || best.1[..t_n].iter().any(|&v| v <= lo + edge),
        evaluations: evaluations + 1,
        decades: best.1,
    })
}
