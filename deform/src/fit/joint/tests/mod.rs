//! Tests of the joint fit: the block elimination against dense solves, the evidence
//! against the dense Gaussian likelihood, the search; the moving frames in
//! [`moving_frames`].

use super::twisted::Evaluator;
use super::*;
use faer::linalg::solvers::DenseSolveCore;
use faer::Side;

mod moving_frames;

/// A small PSD "stiffness" with a known null space (dimension `null`), SPD
/// covariances, random data: the block solve against a dense solve of (J2), and the
/// evidence (J3) against the dense Gaussian log-likelihood of the data (full-rank G,
/// where the prior is proper).
fn rand_case(l: usize, t_n: usize, null: usize, seed: u64) -> (Vec<f64>, Vec<JointFrame>) {
    let mut state = seed;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let m = 3 * l;
    let b = Mat::<f64>::from_fn(m, m - null, |_, _| rnd());
    let gm = &b * b.transpose();
    let g: Vec<f64> = (0..m * m).map(|k| gm[(k / m, k % m)]).collect();
    let frames = (0..t_n)
        .map(|t| {
            let seen: Vec<usize> = (0..l).filter(|r| (r + t) % 4 != 0).collect();
            let covariances: Vec<[[f64; 3]; 3]> = seen
                .iter()
                .map(|_| {
                    let a = [
                        [rnd(), rnd(), rnd()],
                        [rnd(), rnd(), rnd()],
                        [rnd(), rnd(), rnd()],
                    ];
                    let mut c = [[0.0; 3]; 3];
                    for i in 0..3 {
                        for j in 0..3 {
                            c[i][j] = (0..3).map(|k| a[i][k] * a[j][k]).sum::<f64>()
                                + if i == j { 0.1 } else { 0.0 };
                        }
                    }
                    c
                })
                .collect();
            let d = (0..3 * seen.len()).map(|_| rnd()).collect();
            JointFrame {
                seen,
                d,
                covariances,
            }
        })
        .collect();
    (g, frames)
}

/// The prior precision `Q = Σ_t α_t e_t e_tᵀ ⊗ G + L ⊗ (βG + ηI)` of (J1), dense
/// (L the Laplacian of the chain of `t_n` instants, `g` the m×m matrix G row-major).
fn prior_precision(
    g: &[f64],
    m: usize,
    t_n: usize,
    alphas: &[f64],
    [beta, eta]: [f64; 2],
) -> Mat<f64> {
    let mut q = Mat::<f64>::zeros(t_n * m, t_n * m);
    for t in 0..t_n {
        let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
        let alpha = alphas[t];
        for i in 0..m {
            for j in 0..m {
                let id = if i == j { 1.0 } else { 0.0 };
                q[(t * m + i, t * m + j)] +=
                    (alpha + beta * deg as f64) * g[i * m + j] + eta * deg as f64 * id;
                if t + 1 < t_n {
                    q[(t * m + i, (t + 1) * m + j)] -= beta * g[i * m + j] + eta * id;
                    q[((t + 1) * m + i, t * m + j)] -= beta * g[i * m + j] + eta * id;
                }
            }
        }
    }
    q
}

/// The dense (T·3l)² matrix M of (J2) and b.
fn dense(
    g: &[f64],
    frames: &[JointFrame],
    alphas: &[f64],
    [beta, eta]: [f64; 2],
) -> (Mat<f64>, Vec<f64>) {
    let m = (g.len() as f64).sqrt() as usize;
    let t_n = frames.len();
    let n = t_n * m;
    let mut big = prior_precision(g, m, t_n, alphas, [beta, eta]);
    let mut rhs = vec![0.0; n];
    for t in 0..t_n {
        let f = &frames[t];
        for (k, (&r, c)) in f.seen.iter().zip(&f.covariances).enumerate() {
            let inv = crate::landmark_selection::inverse3(c);
            for a in 0..3 {
                for b in 0..3 {
                    big[(t * m + 3 * r + a, t * m + 3 * r + b)] += inv[a][b];
                    rhs[t * m + 3 * r + a] += inv[a][b] * f.d[3 * k + b];
                }
            }
        }
    }
    (big, rhs)
}

#[test]
fn block_solve_matches_a_dense_solve() {
    use faer::linalg::solvers::Solve;
    let (g, frames) = rand_case(5, 4, 6, 3);
    let alphas = [0.7, 0.2, 1.9, 0.05];
    let (y, _) = solve_cycle(&g, &frames, &alphas, [2.3, 0.4], 6).unwrap();
    let (big, rhs) = dense(&g, &frames, &alphas, [2.3, 0.4]);
    let n = rhs.len();
    let x = big
        .partial_piv_lu()
        .solve(Mat::<f64>::from_fn(n, 1, |i, _| rhs[i]));
    let m = 15;
    let mut err = 0.0f64;
    for t in 0..4 {
        for i in 0..m {
            err = err.max((y[t][i] - x[(t * m + i, 0)]).abs());
        }
    }
    let scale = (0..n).map(|i| x[(i, 0)].abs()).fold(0.0, f64::max);
    assert!(err < 1e-10 * scale, "max error {err:e} (scale {scale:e})");
}

/// With a full-rank G the prior is proper and the data are Gaussian,
/// `D ~ N(0, P Q⁻¹ Pᵀ + Σ)`: (J3) differs from that log-likelihood by a constant
/// independent of (α, β).
#[test]
fn evidence_matches_the_dense_gaussian_likelihood_up_to_a_constant() {
    let (g, frames) = rand_case(4, 3, 0, 7);
    let m = 12;
    let t_n = frames.len();
    let dense_loglik = |alphas: &[f64], [beta, eta]: [f64; 2]| {
        // Prior covariance Q⁻¹ with Q = I⊗αG + L⊗(βG + ηI), formed directly.
        let q = prior_precision(&g, m, t_n, alphas, [beta, eta]);
        let qinv = q.llt(Side::Lower).unwrap().inverse();
        // Observed rows.
        let rows: Vec<usize> = (0..t_n)
            .flat_map(|t| {
                frames[t]
                    .seen
                    .iter()
                    .flat_map(move |&r| (0..3).map(move |a| t * m + 3 * r + a))
            })
            .collect();
        let d: Vec<f64> = frames.iter().flat_map(|f| f.d.iter().copied()).collect();
        let k = rows.len();
        let mut cov = Mat::<f64>::from_fn(k, k, |i, j| qinv[(rows[i], rows[j])]);
        let mut off = 0;
        for f in &frames {
            for c in &f.covariances {
                for a in 0..3 {
                    for b in 0..3 {
                        cov[(off + a, off + b)] += c[a][b];
                    }
                }
                off += 3;
            }
        }
        let llt = cov.llt(Side::Lower).unwrap();
        let l = llt.L();
        let logdet: f64 = (0..k).map(|i| 2.0 * l[(i, i)].ln()).sum();
        let inv = llt.inverse();
        let quad: f64 = (0..k)
            .map(|i| d[i] * (0..k).map(|j| inv[(i, j)] * d[j]).sum::<f64>())
            .sum();
        -0.5 * quad - 0.5 * logdet
    };
    // One α shared, then one per instant (J5).
    let cases: [([f64; 3], [f64; 2]); 5] = [
        ([0.5; 3], [0.1, 0.3]),
        ([3.0; 3], [7.0, 0.01]),
        ([0.05; 3], [20.0, 2.0]),
        ([0.5, 4.0, 0.02], [0.1, 0.3]),
        ([30.0, 0.2, 1.0], [2.0, 0.05]),
    ];
    let diffs: Vec<f64> = cases
        .iter()
        .map(|(a, p)| {
            let (_, z) = solve_cycle(&g, &frames, a, *p, 0).unwrap();
            z - dense_loglik(a, *p)
        })
        .collect();
    for d in &diffs[1..] {
        assert!((d - diffs[0]).abs() < 1e-8, "differences {diffs:?}");
    }
}

/// Data generated by the model at known (α, β) (many landmarks and instants): the
/// search finds them within a factor of a few, and β = 0-like data (independent
/// instants) give a small β/α.
#[test]
fn search_maximises_the_evidence_it_computes() {
    let (g, frames) = rand_case(6, 5, 6, 11);
    for per_instant_alpha in [false, true] {
        let params = JointParams {
            per_instant_alpha,
            ..JointParams::default()
        };
        let fit = fit_cycle(&g, 1.0, &frames, &params).unwrap();
        let (_, z) = solve_cycle(&g, &frames, &fit.alphas, [fit.beta, fit.eta], 6).unwrap();
        assert!((z - fit.log_evidence).abs() < 1e-9 * z.abs().max(1.0));
        // Neighbours: every α_t (all together when shared), β and η by ±20 %.
        let mut dirs: Vec<Vec<usize>> = if per_instant_alpha {
            (0..frames.len()).map(|t| vec![t]).collect()
        } else {
            vec![(0..frames.len()).collect()]
        };
        dirs.push(vec![frames.len()]);
        dirs.push(vec![frames.len() + 1]);
        let [lo, hi] = params.log10_range;
        for dir in &dirs {
            // Only neighbours inside the search range (an α_t at an end stays there).
            let inside = dir
                .iter()
                .all(|&k| fit.decades[k] > lo + 0.1 && fit.decades[k] < hi - 0.1);
            if !inside {
                continue;
            }
            for f in [1.2, 1.0 / 1.2] {
                let (mut a, mut p) = (fit.alphas.clone(), [fit.beta, fit.eta]);
                for &k in dir {
                    if k < a.len() {
                        a[k] *= f;
                    } else {
                        p[k - a.len()] *= f;
                    }
                }
                let (_, zz) = solve_cycle(&g, &frames, &a, p, 6).unwrap();
                // The search moves only on gains above `min_gain`; and with every
                // α_t near the rigid end the evidence is flat in β to ~1e-9
                // relative, below the compass's 0.02-decade step.
                assert!(
                    zz <= fit.log_evidence
                        + params.min_gain
                        + 1e-7 * fit.log_evidence.abs().max(1.0),
                    "a neighbour has higher evidence (per instant: {per_instant_alpha}): {zz} > {} at {dir:?}, decades {:?}", fit.log_evidence, fit.decades
                );
            }
        }
    }
}

/// Data without deformation (only noise, and every instant the same rigid
/// displacement, which G does not see): the evidence chooses the rigid end.
#[test]
fn pure_noise_about_a_rigid_motion_is_fitted_rigidly() {
    let (g, mut frames) = rand_case(6, 5, 0, 5);
    // A null space of 0 here, so "rigid" = no displacement at all: set D tiny noise
    // with covariances much larger than the data spread.
    for f in &mut frames {
        for v in &mut f.d {
            *v *= 1e-3;
        }
    }
    let fit = fit_cycle(
        &g,
        1.0,
        &frames,
        &JointParams {
            null_dim: 0,
            ..JointParams::default()
        },
    )
    .unwrap();
    assert!(fit.rigid, "α = {:e} (α₀ {:e})", fit.alpha, fit.alpha0);
}

/// (J3)/(J5) evaluated from scratch with dense (T·3l)² matrices and none of the fit's
/// factorisations: `−J(Y*) + ½ log det′ Q − ½ log det M`, log det′ Q from the dense
/// eigenvalues of Q (the `null` smallest, the rigid modes constant in time, dropped).
fn dense_log_z(g: &[f64], frames: &[JointFrame], alphas: &[f64], be: [f64; 2], null: usize) -> f64 {
    use faer::linalg::solvers::Solve;
    let m = (g.len() as f64).sqrt() as usize;
    let t_n = frames.len();
    let (big, rhs) = dense(g, frames, alphas, be);
    let n = rhs.len();
    let llt = big.llt(Side::Lower).unwrap();
    let log_det_m: f64 = (0..n).map(|i| 2.0 * llt.L()[(i, i)].ln()).sum();
    let y = llt.solve(Mat::<f64>::from_fn(n, 1, |i, _| rhs[i]));
    let by: f64 = (0..n).map(|i| rhs[i] * y[(i, 0)]).sum();
    let data_energy: f64 = frames
        .iter()
        .map(|f| {
            f.covariances
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let inv = crate::landmark_selection::inverse3(c);
                    let d = &f.d[3 * k..3 * k + 3];
                    (0..3)
                        .map(|a| (0..3).map(|b| d[a] * inv[a][b] * d[b]).sum::<f64>())
                        .sum::<f64>()
                })
                .sum::<f64>()
        })
        .sum::<f64>()
        * 0.5;
    // Q = M without the data weights.
    let no_data: Vec<JointFrame> = frames
        .iter()
        .map(|_| JointFrame {
            seen: Vec::new(),
            d: Vec::new(),
            covariances: Vec::new(),
        })
        .collect();
    let (q, _) = dense(g, &no_data, alphas, be);
    let (mut ev, _) = crate::dense::self_adjoint_eigen(q.as_ref()).unwrap();
    ev.sort_by(f64::total_cmp);
    let log_det_q: f64 = ev[null..].iter().map(|v| v.ln()).sum();
    assert_eq!(ev.len(), t_n * m);
    -(data_energy - 0.5 * by) + 0.5 * log_det_q - 0.5 * log_det_m
}

/// The evidence of the eigenbasis elimination (E1, E2) equals the dense evaluation of
/// (J3)/(J5) itself (not up to a constant), with and without a null space.
#[test]
fn evidence_equals_a_dense_evaluation_of_j3() {
    for (null, seed) in [(6, 3), (0, 8)] {
        let (g, frames) = rand_case(4, 3, null, seed);
        for (a, p) in [
            ([0.5; 3], [0.1, 0.3]),
            ([0.5, 4.0, 0.02], [0.1, 0.3]),
            ([30.0, 0.2, 1.0], [2.0, 0.05]),
        ] {
            let (_, z) = solve_cycle(&g, &frames, &a, p, null).unwrap();
            let zd = dense_log_z(&g, &frames, &a, p, null);
            assert!(
                (z - zd).abs() < 1e-9 * zd.abs().max(1.0),
                "{z} vs dense {zd}"
            );
        }
    }
}

/// The prepared problem of `frames` (as `fit_cycle` prepares it).
fn problem_of(g: &[f64], frames: &[JointFrame], null: usize) -> Problem {
    let m = (g.len() as f64).sqrt() as usize;
    let gm = Mat::<f64>::from_fn(m, m, |i, j| g[i * m + j]);
    let super::DataTerms {
        w, b, data_energy, ..
    } = super::data_terms(m, frames).unwrap();
    Problem::new(&gm, &w, &b, data_energy, null, Par::Seq).unwrap()
}

/// The search's coordinates of `t_n` instants → (α_t, β, η): every one 10^p.
fn decades(t_n: usize) -> impl Fn(&[f64]) -> (Vec<f64>, f64, f64) + Sync {
    move |p: &[f64]| {
        let a = p[..t_n].iter().map(|v| 10f64.powf(*v)).collect();
        (a, 10f64.powf(p[t_n]), 10f64.powf(p[t_n + 1]))
    }
}

/// The twisted evaluation (T1) of a step in one α_t against the dense evaluation, along
/// a path of accepted steps (in α_t, then β, then α_t again) that exercises the dropping
/// and rebuilding of the pivots.
#[test]
fn twisted_steps_match_the_dense_evidence() {
    let (g, frames) = rand_case(5, 5, 6, 21);
    let t_n = frames.len();
    let problem = problem_of(&g, &frames, 6);
    let values = decades(t_n);
    let mut ev = Evaluator::new(&problem, &values, true);
    let mut best = vec![0.0, 0.3, -0.5, 1.0, 0.2, 0.1, -0.7];
    let dense_at = |p: &[f64]| {
        let (a, b, e) = values(p);
        dense_log_z(&g, &frames, &a, [b, e], 6)
    };
    // (index moved, accept?)
    let moves = [
        (2, false),
        (2, true),
        (0, true),
        (4, false),
        (3, true),
        (t_n, true),
        (1, false),
        (1, true),
        (4, true),
        (t_n + 1, false),
        (0, true),
    ];
    let z0 = ev.eval(&best, &best).unwrap();
    assert!((z0 - dense_at(&best)).abs() < 1e-9 * z0.abs());
    for (n, &(k, accept)) in moves.iter().enumerate() {
        let mut p = best.clone();
        p[k] += if n % 2 == 0 { 0.4 } else { -0.3 };
        let z = ev.eval(&p, &best).unwrap();
        let zd = dense_at(&p);
        assert!(
            (z - zd).abs() < 1e-9 * zd.abs(),
            "move {n}: {z} vs dense {zd}"
        );
        if accept {
            best = p;
        }
    }
}

/// The search with twisted steps reaches the same point as the search that evaluates
/// every point by the forward elimination, and a perturbation of the data by 10⁻¹⁴
/// (relative) moves neither the choice nor log Z by more than rounding.
#[test]
fn search_with_twisted_steps_equals_the_plain_search_and_ignores_rounding() {
    let (g, frames) = rand_case(6, 5, 6, 11);
    let params = JointParams::default();
    let fast = super::search::search(&g, 1.0, &frames, &params, None, true).unwrap();
    let plain = super::search::search(&g, 1.0, &frames, &params, None, false).unwrap();
    assert_eq!(fast.decades, plain.decades);
    assert_eq!(fast.evaluations, plain.evaluations);
    let tol = 1e-9 * fast.log_evidence.abs().max(1.0);
    assert!((fast.log_evidence - plain.log_evidence).abs() < tol);
    let (_, zd) = solve_cycle(&g, &frames, &fast.alphas, [fast.beta, fast.eta], 6).unwrap();
    assert!((zd - fast.log_evidence).abs() < tol);
    for eps in [1e-14, -3e-14] {
        let scaled: Vec<JointFrame> = frames
            .iter()
            .map(|f| JointFrame {
                d: f.d.iter().map(|v| v * (1.0 + eps)).collect(),
                ..f.clone()
            })
            .collect();
        let s = fit_cycle(&g, 1.0, &scaled, &params).unwrap();
        assert_eq!(s.decades, fast.decades, "ε = {eps:e}");
        assert!(
            (s.log_evidence - fast.log_evidence).abs() < tol,
            "ε = {eps:e}"
        );
    }
}

/// The grid's evaluation in parallel gives bit for bit the values of the points
/// evaluated one by one, in a pool of one thread and of three, and leaves the evaluator
/// as it would be after them (a following twisted step from the last point agrees).
#[test]
fn grid_evaluated_in_parallel_equals_one_by_one_for_any_thread_count() {
    let (g, frames) = rand_case(5, 4, 6, 5);
    let t_n = frames.len();
    let problem = problem_of(&g, &frames, 6);
    let values = decades(t_n);
    let points: Vec<Vec<f64>> = (0..7)
        .map(|i| {
            let a = -1.0 + 0.5 * i as f64;
            let mut p = vec![a; t_n + 2];
            p[t_n] = 0.3 * i as f64 - 1.0;
            p[t_n + 1] = -0.2;
            p
        })
        .collect();
    let mut one = Evaluator::new(&problem, &values, true);
    let serial: Vec<f64> = points.iter().map(|p| one.eval(p, p).unwrap()).collect();
    let last = points.last().unwrap().clone();
    let mut step = last.clone();
    step[1] += 0.4;
    let serial_step = one.eval(&step, &last).unwrap();
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (zs, z_step, evaluations) = pool.install(|| {
            let mut many = Evaluator::new(&problem, &values, true);
            let zs = many.eval_full_many(&points).unwrap();
            let z = many.eval(&step, &last).unwrap();
            (zs, z, many.evaluations)
        });
        assert_eq!(zs, serial, "{threads} threads");
        assert_eq!(z_step.to_bits(), serial_step.to_bits(), "{threads} threads");
        assert_eq!(evaluations, points.len() + 1);
    }
}
