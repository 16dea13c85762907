//! Solver tests: operator properties, Galerkin coarse operator, iterative vs direct,
//! free-space monopole vs e^{ikr}/(4πr) (PML reflection), reciprocity, determinism,
//! bad input. Small grids: the dev profile runs these in seconds.
mod common;

use std::f64::consts::PI;

use acoustics::error::AcousticsError;
use acoustics::farfield::{Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec};
use acoustics::helmholtz::{solve, solve_direct, SolverParams};
use acoustics::krylov::Method;
use acoustics::multigrid::{galerkin, prolong_add, restrict};
use acoustics::source::Source;
use acoustics::stencil::Stencil;
use acoustics::stencil_classes::ClassStencil;
use acoustics::voxelize::fill_sphere;
use num_complex::{Complex, Complex64};

const C: f64 = 343.0;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
}

/// A pseudo-random complex vector on the active nodes (zero elsewhere), from `seed`.
fn random_on_active(active: &[bool], mut seed: u64) -> Vec<Complex64> {
    active
        .iter()
        .map(|&a| {
            if a {
                Complex64::new(lcg(&mut seed), lcg(&mut seed))
            } else {
                Complex64::new(0.0, 0.0)
            }
        })
        .collect()
}

/// Free-space grid of half-size `half` wavelengths at `ppw`, frequency f.
fn free_grid(f: f64, ppw: f64, half: f64) -> (Grid, f64, f64) {
    let lambda = C / f;
    let h = lambda / ppw;
    let l = half * lambda;
    let spec = GridSpec::new([-l; 3], [l; 3], h, 0.5 * lambda, f);
    (Grid::new(&spec).unwrap(), 2.0 * PI / lambda, l)
}

/// Interpolates a nodal field at x.
fn interp(grid: &Grid, u: &[Complex64], x: [f64; 3]) -> Complex64 {
    let c = grid.cell_of(x).unwrap();
    let p0 = grid.node_position(c[0], c[1], c[2]);
    let t = [
        (x[0] - p0[0]) / grid.h,
        (x[1] - p0[1]) / grid.h,
        (x[2] - p0[2]) / grid.h,
    ];
    let mut v = Complex64::new(0.0, 0.0);
    for d in 0..8 {
        let b = [d & 1, (d >> 1) & 1, d >> 2];
        let w: f64 = (0..3)
            .map(|a| if b[a] == 1 { t[a] } else { 1.0 - t[a] })
            .product();
        v += u[grid.node_index(c[0] + b[0], c[1] + b[1], c[2] + b[2])] * w;
    }
    v
}

#[test]
fn stiffness_annihilates_constants_and_operator_is_symmetric() {
    let (mut grid, _, l) = free_grid(40e3, 8.0, 0.3);
    fill_sphere(&mut grid, [0.0; 3], 0.5 * l);
    // k → 0 limit with no PML effect on interior rows: A·1 = 0 away from the PML.
    let a = Stencil::assemble(&grid, 1e-9, Complex64::new(1.0, 0.0), 0.5);
    let ones = vec![Complex64::new(1.0, 0.0); a.len()];
    let mut y = vec![Complex64::new(0.0, 0.0); a.len()];
    a.apply(&ones, &mut y);
    let m = grid.nodes();
    let (lo, hi) = grid.physical_box();
    for k in 1..m[2] - 1 {
        for j in 1..m[1] - 1 {
            for i in 1..m[0] - 1 {
                let p = grid.node_position(i, j, k);
                if (0..3).all(|ax| p[ax] > lo[ax] + grid.h && p[ax] < hi[ax] - grid.h) {
                    assert!(
                        y[grid.node_index(i, j, k)].norm() < 1e-12 * grid.h,
                        "row sum at {i},{j},{k}"
                    );
                }
            }
        }
    }
    // complex symmetry A_ij = A_ji with the PML, at a real wavenumber
    let a = Stencil::assemble(&grid, 2.0 * PI * 40e3 / C, Complex64::new(1.0, 0.5), 0.5);
    let (_, trip) = a.triplets();
    let mut map = std::collections::HashMap::new();
    for &(r, c, v) in &trip {
        map.insert((r, c), v);
    }
    for (&(r, c), v) in &map {
        let w = map.get(&(c, r)).copied().unwrap_or_default();
        assert!(
            (v - w).norm() <= 1e-13 * v.norm().max(1e-30),
            "asymmetry at {r},{c}"
        );
    }
}

/// A shifted operator on a grid with a spherical hole, and its Galerkin coarse operator.
fn sphere_hole_and_its_galerkin_operator() -> (Stencil, Stencil) {
    let (mut grid, k, l) = free_grid(40e3, 6.0, 0.4);
    fill_sphere(&mut grid, [0.1 * l, 0.0, 0.0], 0.45 * l);
    let a = Stencil::assemble(&grid, k, Complex64::new(1.0, 0.5), 0.5);
    let c = galerkin(&a);
    (a, c)
}

/// Restriction is the transpose of prolongation on a grid with a hole (inactive nodes on
/// both sides of the interior fast path and on the faces): ⟨P x_c, y_f⟩ = ⟨x_c, Pᵀ y_f⟩
/// for random vectors, and Pᵀ of a vector that vanishes off the active nodes ignores
/// what the inactive entries hold.
#[test]
fn restriction_is_the_transpose_of_prolongation() {
    let (a, c) = sphere_hole_and_its_galerkin_operator();
    let xc = random_on_active(&c.active, 3);
    let yf = random_on_active(&a.active, 5);
    let mut pxc = vec![Complex64::new(0.0, 0.0); a.len()];
    prolong_add(&a, &c, &xc, &mut pxc);
    let mut pty = vec![Complex64::new(0.0, 0.0); c.len()];
    restrict(&a, &c, &yf, &mut pty);
    let lhs: Complex64 = pxc.iter().zip(&yf).map(|(p, y)| p * y).sum();
    let rhs: Complex64 = xc.iter().zip(&pty).map(|(x, p)| x * p).sum();
    assert!((lhs - rhs).norm() <= 1e-12 * lhs.norm(), "{lhs} vs {rhs}");
    // garbage on the inactive fine nodes is not read
    let mut dirty = yf.clone();
    for (v, &act) in dirty.iter_mut().zip(&a.active) {
        if !act {
            *v = Complex64::new(1e6, -1e6);
        }
    }
    let mut pt_dirty = vec![Complex64::new(0.0, 0.0); c.len()];
    restrict(&a, &c, &dirty, &mut pt_dirty);
    assert_eq!(pt_dirty, pty);
}

#[test]
fn galerkin_operator_equals_pt_a_p() {
    let (a, c) = sphere_hole_and_its_galerkin_operator();
    let xc = random_on_active(&c.active, 7);
    let mut xf = vec![Complex64::new(0.0, 0.0); a.len()];
    prolong_add(&a, &c, &xc, &mut xf);
    let mut af = vec![Complex64::new(0.0, 0.0); a.len()];
    a.apply(&xf, &mut af);
    let mut lhs = vec![Complex64::new(0.0, 0.0); c.len()];
    restrict(&a, &c, &af, &mut lhs);
    let mut rhs = vec![Complex64::new(0.0, 0.0); c.len()];
    c.apply(&xc, &mut rhs);
    let num: f64 = lhs
        .iter()
        .zip(&rhs)
        .map(|(a, b)| (a - b).norm_sqr())
        .sum::<f64>()
        .sqrt();
    let den: f64 = lhs.iter().map(|a| a.norm_sqr()).sum::<f64>().sqrt();
    assert!(num <= 1e-12 * den, "PᵀAP mismatch {num} / {den}");
}

#[test]
fn iterative_matches_direct_on_small_sphere() {
    let (mut grid, k, l) = free_grid(40e3, 6.0, 0.3);
    fill_sphere(&mut grid, [0.0; 3], 0.6 * l);
    let src = Source::Monopole([0.05 * l, 0.1 * l, 0.9 * l]);
    let mut params = SolverParams::default();
    params.krylov.tol = 1e-10;
    let methods = [Method::BiCgStab, Method::Fgmres(30), Method::Idrs(4)];
    for (method, single_precision) in methods.iter().flat_map(|&m| [(m, true), (m, false)]) {
        params.krylov.method = method;
        params.mg.single_precision = single_precision;
        let it = solve(&grid, k, &src, &params, &mut |_, _| {}).unwrap();
        let di = solve_direct(&grid, k, &src, params.blend).unwrap();
        assert!(
            di.info.residual < 1e-10,
            "direct residual {}",
            di.info.residual
        );
        let num: f64 =
            it.u.iter()
                .zip(&di.u)
                .map(|(a, b)| (a - b).norm_sqr())
                .sum::<f64>()
                .sqrt();
        let den: f64 = di.u.iter().map(|a| a.norm_sqr()).sum::<f64>().sqrt();
        assert!(
            num / den < 1e-8,
            "{method:?} (f32 V-cycle: {single_precision}): iterative vs direct {}",
            num / den
        );
        assert!(it.info.iterations > 0 && it.info.history.len() == it.info.iterations);
    }
}

/// Far field of a free-space monopole vs e^{−ik x̂·x₀}/(4π), and near field vs exact
/// (this bounds PML reflection + dispersion); error must fall with h at ≥ 1.5 order
/// from 5 to 10 nodes per wavelength.
#[test]
fn free_space_monopole_converges_to_exact() {
    let mut errs = Vec::new();
    for ppw in [5.0, 10.0] {
        let (grid, k, l) = free_grid(40e3, ppw, 0.35);
        let x0 = [0.013 * l, -0.021 * l, 0.3 * l];
        let sol = solve(
            &grid,
            k,
            &Source::Monopole(x0),
            &SolverParams::default(),
            &mut |_, _| {},
        )
        .unwrap();
        let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], 0.0).unwrap();
        let ff = FarField::new(&grid, &sol.u, k, &cut).unwrap();
        let mut e: f64 = 0.0;
        for t in 0..=8 {
            let th = PI * t as f64 / 8.0;
            let d = [th.sin() * 0.6f64.cos(), th.sin() * 0.6f64.sin(), th.cos()];
            let ex = Complex64::from_polar(
                1.0 / (4.0 * PI),
                -k * (d[0] * x0[0] + d[1] * x0[1] + d[2] * x0[2]),
            );
            let v = ff.eval(d);
            let vd = ff.eval_direct(d);
            assert!(
                (v - vd).norm() <= 1e-9 * vd.norm(),
                "separable vs direct far field"
            );
            e = e.max((v - ex).norm() / ex.norm());
        }
        // near field: nodal relative L2 error over the physical region, |x − x₀| > λ/2
        let (lo, hi) = grid.physical_box();
        let m = grid.nodes();
        let (mut e2, mut n2) = (0.0, 0.0);
        for kk in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    let p = grid.node_position(i, j, kk);
                    if (0..3).any(|a| p[a] < lo[a] || p[a] > hi[a]) {
                        continue;
                    }
                    let r =
                        ((p[0] - x0[0]).powi(2) + (p[1] - x0[1]).powi(2) + (p[2] - x0[2]).powi(2))
                            .sqrt();
                    if r < PI / k {
                        continue;
                    }
                    let exact = Complex64::from_polar(1.0 / (4.0 * PI * r), k * r);
                    e2 += (sol.u[grid.node_index(i, j, kk)] - exact).norm_sqr();
                    n2 += exact.norm_sqr();
                }
            }
        }
        let near = (e2 / n2).sqrt();
        errs.push((e, near));
    }
    let rate = (errs[0].0 / errs[1].0).log2();
    eprintln!("free-space monopole errors (far, near) at 5, 10 ppw: {errs:?}, rate {rate:.2}");
    // A complex relative error e bounds the gain error by 20·log10(1 + e) dB; the 0.5 dB
    // accuracy bar of issue 5 is e ≤ 0.059.
    assert!(errs[1].0 < 0.059, "far-field error at 10 ppw {}", errs[1].0);
    assert!(
        errs[1].1 < 0.059,
        "near-field error at 10 ppw {}",
        errs[1].1
    );
    assert!(rate > 1.5, "observed far-field rate {rate} ({errs:?})");
}

#[test]
fn reciprocity_swap_source_and_receiver() {
    let (mut grid, k, l) = free_grid(40e3, 8.0, 0.4);
    fill_sphere(&mut grid, [0.1 * l, 0.0, 0.0], 0.5 * l);
    let xa = [0.1 * l, 0.0, 0.75 * l];
    let xb = [-0.7 * l, 0.3 * l, -0.2 * l];
    let mut params = SolverParams::default();
    params.krylov.tol = 1e-9;
    let ua = solve(&grid, k, &Source::Monopole(xa), &params, &mut |_, _| {}).unwrap();
    let ub = solve(&grid, k, &Source::Monopole(xb), &params, &mut |_, _| {}).unwrap();
    let gab = interp(&grid, &ua.u, xb);
    let gba = interp(&grid, &ub.u, xa);
    let rel = (gab - gba).norm() / gab.norm();
    assert!(rel < 1e-3, "reciprocity {rel}: {gab} vs {gba}");
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let (mut grid, k, l) = free_grid(40e3, 6.0, 0.4);
    fill_sphere(&mut grid, [0.0; 3], 0.5 * l);
    let src = Source::Monopole([0.0, 0.0, 0.8 * l]);
    for method in [Method::BiCgStab, Method::Fgmres(30), Method::Idrs(4)] {
        let mut params = SolverParams::default();
        params.krylov.method = method;
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| solve(&grid, k, &src, &params, &mut |_, _| {}).unwrap())
        };
        let a = run(1);
        let b = run(3);
        assert_eq!(a.info.iterations, b.info.iterations, "{method:?}");
        assert!(
            a.u.iter().zip(&b.u).all(|(x, y)| x == y),
            "{method:?}: not bit-identical"
        );
    }
}

#[test]
fn bad_sources_and_sizes_are_refused() {
    let (mut grid, k, l) = free_grid(40e3, 6.0, 0.4);
    fill_sphere(&mut grid, [0.0; 3], 0.5 * l);
    let p = SolverParams::default();
    let e = solve(&grid, k, &Source::Monopole([0.0; 3]), &p, &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, AcousticsError::SourceInTissue { .. }), "{e}");
    let (lo, _) = grid.physical_box();
    let e = solve(
        &grid,
        k,
        &Source::Monopole([lo[0] - 2.0 * grid.h, 0.0, 0.0]),
        &p,
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            AcousticsError::SourceOutsideAir {
                region: "in the PML",
                ..
            }
        ),
        "{e}"
    );
    let e = solve(
        &grid,
        k,
        &Source::Monopole([1.0, 0.0, 0.0]),
        &p,
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(matches!(e, AcousticsError::SourceOutsideAir { .. }), "{e}");
    // memory: estimate first, refuse with the estimate, before allocating
    let spec = GridSpec {
        memory_limit_bytes: 1 << 30,
        ..GridSpec::new([-1.0; 3], [1.0; 3], 1e-3, 0.01, 40e3)
    };
    let e = Grid::new(&spec).unwrap_err();
    match e {
        AcousticsError::TooLarge {
            estimate_bytes,
            limit_bytes,
            ..
        } => {
            assert!(estimate_bytes > limit_bytes && estimate_bytes > 8_000_000_000u64 * 100)
        }
        other => panic!("{other}"),
    }
    // non-convergence is an error carrying the residual
    let mut p2 = SolverParams::default();
    p2.krylov.max_iter = 2;
    let e = solve(
        &grid,
        k,
        &Source::Monopole([0.0, 0.0, 0.8 * l]),
        &p2,
        &mut |_, _| {},
    )
    .unwrap_err();
    match e {
        AcousticsError::NotConverged {
            residual,
            history,
            iterations,
            ..
        } => {
            assert!(residual > 1e-6 && iterations == 2 && history.len() == 2)
        }
        other => panic!("{other}"),
    }
}

/// Σ_j |a_ij| |x_j| per row of a dense stencil: the scale of the rounding of (A x)_i.
fn rounding_scale(dense: &Stencil, x: &[Complex64]) -> Vec<f64> {
    let abs_x: Vec<Complex64> = x.iter().map(|v| Complex64::new(v.norm(), 0.0)).collect();
    let abs_dense = Stencil {
        m: dense.m,
        st: dense
            .st
            .iter()
            .map(|v| Complex64::new(v.norm(), 0.0))
            .collect(),
        active: dense.active.clone(),
    };
    let mut scale = vec![Complex64::new(0.0, 0.0); x.len()];
    abs_dense.apply(&abs_x, &mut scale);
    scale.iter().map(|v| v.re).collect()
}

/// The class-compressed operator is the dense one: on a grid with PML on every face and
/// a spherical hole (so runs of every length and boundary rows occur), both application
/// paths agree with the dense stencil to rounding, relative to Σ|a_ij||x_j| per row; the
/// class table is far smaller than the node count; the residual form is b − A x and the
/// fused Jacobi step is x + ω D⁻¹ (b − A x) with the dense diagonal.
#[test]
fn class_compressed_stencil_applies_the_dense_operator() {
    let (mut grid, k, l) = free_grid(40e3, 10.0, 0.5);
    fill_sphere(&mut grid, [0.1 * l, 0.0, -0.05 * l], 0.45 * l);
    let dense = Stencil::assemble(&grid, k, Complex64::new(1.0, 0.5), 0.5);
    let classes = ClassStencil::from_stencil(&dense);
    assert_eq!(classes.unknowns(), dense.unknowns());
    assert!(
        classes.classes() * 5 < dense.unknowns(),
        "{} classes for {} unknowns",
        classes.classes(),
        dense.unknowns()
    );
    let n = dense.len();
    let x = random_on_active(&dense.active, 7);
    let b: Vec<Complex64> = (0..n).map(|i| Complex64::new(i as f64, 1.0)).collect();
    let mut reference = vec![Complex64::new(0.0, 0.0); n];
    dense.apply(&x, &mut reference);
    let scale = rounding_scale(&dense, &x);
    let mut fast = vec![Complex64::new(0.0, 0.0); n];
    let mut portable = vec![Complex64::new(0.0, 0.0); n];
    let mut residual = vec![Complex64::new(0.0, 0.0); n];
    classes.apply(&x, &mut fast);
    classes.apply_portable(&x, &mut portable);
    classes.residual(&x, &b, &mut residual);
    let omega = 0.3;
    let mut jacobi = vec![Complex64::new(0.0, 0.0); n];
    let mut from_zero = vec![Complex64::new(0.0, 0.0); n];
    classes.jacobi_step(&x, &b, omega, &mut jacobi);
    classes.jacobi_from_zero(&b, omega, &mut from_zero);
    let mut worst = [0.0f64; 5];
    for i in 0..n {
        if !dense.active[i] {
            for v in [fast[i], portable[i], jacobi[i], from_zero[i]] {
                assert_eq!(v, Complex64::new(0.0, 0.0));
            }
            continue;
        }
        let s = scale[i].max(f64::MIN_POSITIVE);
        let d = dense.st[27 * i + 13];
        worst[0] = worst[0].max((fast[i] - reference[i]).norm() / s);
        worst[1] = worst[1].max((portable[i] - reference[i]).norm() / s);
        worst[2] = worst[2].max((residual[i] - (b[i] - fast[i])).norm() / (b[i].norm() + s));
        let expected = x[i] + omega * (b[i] - reference[i]) / d;
        let jacobi_scale = x[i].norm() + omega * (b[i].norm() + s) / d.norm();
        worst[3] = worst[3].max((jacobi[i] - expected).norm() / jacobi_scale);
        worst[4] =
            worst[4].max((from_zero[i] - omega * b[i] / d).norm() / (omega * b[i] / d).norm());
    }
    eprintln!(
        "{} classes for {} unknowns; worst relative difference: fast {:.1e}, portable {:.1e}, residual {:.1e}, Jacobi step {:.1e}, Jacobi from zero {:.1e}",
        classes.classes(),
        dense.unknowns(),
        worst[0],
        worst[1],
        worst[2],
        worst[3],
        worst[4]
    );
    assert!(worst.iter().all(|&w| w < 1e-14), "{worst:?}");
}

/// The single-precision class stencil (the V-cycle's smoother) applies the dense
/// operator to f32 rounding on the same grid: runs of one node (the PML's graded layers,
/// the cells by the hole), short tails and long runs alike, on the vectorised and the
/// portable path, relative to Σ|a_ij||x_j| per row. A wrong slot or row gives O(1).
#[test]
fn class_compressed_stencil_in_single_precision_applies_the_dense_operator() {
    let (mut grid, k, l) = free_grid(40e3, 10.0, 0.5);
    fill_sphere(&mut grid, [0.1 * l, 0.0, -0.05 * l], 0.45 * l);
    let dense = Stencil::assemble(&grid, k, Complex64::new(1.0, 0.5), 0.5);
    let classes = ClassStencil::<f32>::from_stencil(&dense);
    let n = dense.len();
    let x = random_on_active(&dense.active, 11);
    let x32: Vec<Complex<f32>> = x
        .iter()
        .map(|v| Complex::new(v.re as f32, v.im as f32))
        .collect();
    let mut reference = vec![Complex64::new(0.0, 0.0); n];
    dense.apply(&x, &mut reference);
    let scale = rounding_scale(&dense, &x);
    let mut fast = vec![Complex::new(0.0f32, 0.0); n];
    let mut portable = vec![Complex::new(0.0f32, 0.0); n];
    classes.apply(&x32, &mut fast);
    classes.apply_portable(&x32, &mut portable);
    let mut worst = [0.0f64; 2];
    for i in 0..n {
        if !dense.active[i] {
            assert_eq!(fast[i], Complex::new(0.0, 0.0));
            continue;
        }
        let scale = scale[i].max(f64::MIN_POSITIVE);
        for (w, y) in worst.iter_mut().zip([fast[i], portable[i]]) {
            let y = Complex64::new(y.re as f64, y.im as f64);
            *w = w.max((y - reference[i]).norm() / scale);
        }
    }
    eprintln!(
        "f32 class stencil: worst relative difference fast {:.1e}, portable {:.1e}",
        worst[0], worst[1]
    );
    assert!(worst.iter().all(|&w| w < 4e-6), "{worst:?}");
}
