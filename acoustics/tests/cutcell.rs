//! The cut-cell boundary (`acoustics::cutcell`) against the analytic sphere series, a
//! closed thin shell that must not leak, and the observed order of convergence on a
//! thin-walled open cavity with the source inside.

mod common;

use std::f64::consts::PI;

use acoustics::cutcell::{self, CutGeometry, CutParams};
use acoustics::farfield::{Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec, SPEED_OF_SOUND};
use acoustics::helmholtz::SolverParams;
use num_complex::Complex64;

/// A closed icosphere (outward triangles) of radius r about c, `level` subdivisions.
fn icosphere(c: [f64; 3], r: f64, level: usize, inward: bool) -> Vec<[[f64; 3]; 3]> {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let norm = |p: [f64; 3]| {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / l, p[1] / l, p[2] / l]
    };
    v = v.into_iter().map(norm).collect();
    for _ in 0..level {
        let mut cache = std::collections::HashMap::new();
        let mut mid = |a: usize, b: usize, v: &mut Vec<[f64; 3]>| {
            *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let m = norm([
                    (v[a][0] + v[b][0]) / 2.0,
                    (v[a][1] + v[b][1]) / 2.0,
                    (v[a][2] + v[b][2]) / 2.0,
                ]);
                v.push(m);
                v.len() - 1
            })
        };
        let mut nf = Vec::new();
        for [a, b, cc] in f {
            let (ab, bc, ca) = (mid(a, b, &mut v), mid(b, cc, &mut v), mid(cc, a, &mut v));
            nf.extend([[a, ab, ca], [b, bc, ab], [cc, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    f.into_iter()
        .map(|[a, b, cc]| {
            let p = |i: usize| [c[0] + r * v[i][0], c[1] + r * v[i][1], c[2] + r * v[i][2]];
            if inward {
                [p(a), p(cc), p(b)]
            } else {
                [p(a), p(b), p(cc)]
            }
        })
        .collect()
}

/// Grid of spacing h around the box [lo, hi] (PML for frequency f): an air margin of
/// max(6h, 0.15 λ), a PML of max(8 cells, λ/4) — thinner than the defaults, to keep the
/// tests small; the far-field comparisons here are between grids of the same layout.
fn grid_around(lo: [f64; 3], hi: [f64; 3], h: f64, f: f64) -> Grid {
    let lambda = SPEED_OF_SOUND / f;
    let mut spec = GridSpec::new(lo, hi, h, (0.15 * lambda).max(6.0 * h), f);
    spec.pml.min_wavelengths = 0.25;
    Grid::new(&spec).unwrap()
}

/// Cut-cell far field on `dirs` of a monopole at `x0` next to `surface`, solved with
/// `solver`.
#[allow(clippy::too_many_arguments)]
fn cut_far_field(
    surface: &[[[f64; 3]; 3]],
    lo: [f64; 3],
    hi: [f64; 3],
    x0: [f64; 3],
    h: f64,
    f: f64,
    params: CutParams,
    solver: &SolverParams,
    dirs: &[[f64; 3]],
) -> (Vec<Complex64>, CutGeometry, Grid, Vec<Complex64>) {
    let lo2 = [lo[0].min(x0[0]), lo[1].min(x0[1]), lo[2].min(x0[2])];
    let hi2 = [hi[0].max(x0[0]), hi[1].max(x0[1]), hi[2].max(x0[2])];
    let mut grid = grid_around(lo2, hi2, h, f);
    let geo = CutGeometry::new(&grid, surface, params).unwrap();
    grid.tissue.copy_from_slice(&geo.solid);
    let k = 2.0 * PI * f / grid.c;
    let sol = cutcell::solve(&grid, &geo, k, x0, solver, &mut |_, _| {}).unwrap();
    eprintln!(
        "  h {:.3e}: {} unknowns ({} extra), {} iterations, levels {:?}",
        h,
        sol.info.unknowns,
        geo.extra(),
        sol.info.iterations,
        sol.info.level_unknowns
    );
    let cut = Cutoff::for_grid(&grid, lo2, hi2, h).unwrap();
    let ff = FarField::new(&grid, &sol.u, k, &cut).unwrap();
    (ff.eval_many(dirs), geo, grid, sol.u)
}

fn polar_dirs(n: usize) -> (Vec<f64>, Vec<[f64; 3]>) {
    let th: Vec<f64> = (0..n).map(|i| PI * i as f64 / (n - 1) as f64).collect();
    let d = th.iter().map(|t| [t.sin(), 0.0, t.cos()]).collect();
    (th, d)
}

fn rel_l2(a: &[Complex64], b: &[Complex64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).norm_sqr()).sum();
    let den: f64 = b.iter().map(|y| y.norm_sqr()).sum();
    (num / den).sqrt()
}

/// Rigid sphere, monopole at r₀ = 1.5 a, ka = 3: the cut-cell far field converges to the
/// series at second order (the staircase of the same grids is first order), and meets
/// 0.5 dB at 8 nodes per wavelength.
#[test]
fn sphere_monopole_converges_at_second_order_to_the_series() {
    let f = 40e3;
    let k = 2.0 * PI * f / SPEED_OF_SOUND;
    let a = 3.0 / k;
    let surface = icosphere([0.0; 3], a, 5, false);
    let (th, dirs) = polar_dirs(37);
    let exact: Vec<Complex64> = th
        .iter()
        .map(|&t| common::series::sphere_monopole(3.0, 1.5, t))
        .collect();
    let lambda = SPEED_OF_SOUND / f;
    let mut errs = Vec::new();
    for ppw in [6.0, 8.0, 12.0] {
        let (u, geo, _, _) = cut_far_field(
            &surface,
            [-a; 3],
            [a; 3],
            [0.0, 0.0, 1.5 * a],
            lambda / ppw,
            f,
            CutParams::default(),
            &SolverParams::default(),
            &dirs,
        );
        assert!(geo.cut_cells > 0);
        let e = rel_l2(&u, &exact);
        let db = common::series::rms_db(
            &exact.iter().map(|v| v.norm()).collect::<Vec<_>>(),
            &u.iter().map(|v| v.norm()).collect::<Vec<_>>(),
        );
        eprintln!(
            "ppw {ppw}: relative L2 {e:.3e}, RMS {db:.3} dB, cut cells {}",
            geo.cut_cells
        );
        errs.push((ppw, e, db));
    }
    let order = (errs[0].1 / errs[2].1).ln() / (errs[2].0 / errs[0].0).ln();
    eprintln!("observed order 6 → 12 nodes/λ: {order:.2}");
    assert!(order >= 1.5, "observed order {order:.2}");
    assert!(errs[1].2 < 0.5, "RMS {} dB at 8 nodes/λ", errs[1].2);
}

/// A closed spherical shell of outer radius 0.8 λ and wall thickness 0.6 h at
/// frequency f, h = λ/8: its surface, outer radius and h.
fn thin_shell(f: f64) -> (Vec<[[f64; 3]; 3]>, f64, f64) {
    let lambda = SPEED_OF_SOUND / f;
    let h = lambda / 8.0;
    let (ro, ri) = (1.6 * lambda / 2.0, 1.6 * lambda / 2.0 - 0.6 * h);
    let mut surface = icosphere([0.0; 3], ro, 4, false);
    surface.extend(icosphere([0.0; 3], ri, 4, true));
    (surface, ro, h)
}

/// A closed spherical shell of wall thickness 0.6 h with the source outside: with node
/// doubling the cavity inside stays silent (to the solver tolerance); without it the
/// two sides share unknowns and sound leaks in.
#[test]
fn thin_closed_shell_does_not_leak() {
    let f = 40e3;
    let (surface, ro, h) = thin_shell(f);
    let x0 = [0.0, 0.0, ro + 2.0 * h];
    let (_, dirs) = polar_dirs(5);
    let mut interior = Vec::new();
    for double in [true, false] {
        let params = CutParams {
            double_nodes: double,
            ..CutParams::default()
        };
        let (_, geo, grid, u) = cut_far_field(
            &surface,
            [-ro; 3],
            [ro; 3],
            x0,
            h,
            f,
            params,
            &SolverParams::default(),
            &dirs,
        );
        let m = grid.nodes();
        let (mut inside, mut outside) = (0f64, 0f64);
        for kk in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    let p = grid.node_position(i, j, kk);
                    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                    let v = u[grid.node_index(i, j, kk)].norm();
                    if r < ro - 2.1 * h {
                        inside = inside.max(v);
                    } else if r > ro + 1.5 * h && grid.in_physical(p) {
                        outside = outside.max(v);
                    }
                }
            }
        }
        eprintln!(
            "double {double}: extra copies {}, max |u| inside {inside:.3e}, outside {outside:.3e}",
            geo.extra()
        );
        if double {
            assert!(geo.extra() > 0, "a wall of 0.6 h must double nodes");
            // the doubled wall seals the cavity: its air is its own component, removed
            assert!(
                geo.closed_air_unknowns > 0,
                "the sealed cavity was not recognised"
            );
        } else {
            assert_eq!(geo.closed_air_unknowns, 0);
        }
        interior.push(inside / outside);
    }
    assert!(
        interior[0] < 1e-4,
        "doubled: interior/exterior {:.3e}",
        interior[0]
    );
    assert!(
        interior[1] > 1e-2,
        "without doubling the wall should leak: {:.3e}",
        interior[1]
    );
}

/// A closed surface of revolution about the x axis: the closed profile `(x, ρ)` turned
/// through `n_phi` steps (bands on the axis collapse to fans; zero-area triangles dropped).
fn revolve(profile: &[[f64; 2]], n_phi: usize) -> Vec<[[f64; 3]; 3]> {
    let at = |p: [f64; 2], j: usize| {
        let phi = 2.0 * PI * j as f64 / n_phi as f64;
        [p[0], p[1] * phi.cos(), p[1] * phi.sin()]
    };
    let area2 = |t: &[[f64; 3]; 3]| {
        let (u, v) = (
            [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]],
            [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]],
        );
        let c = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
    };
    let mut out = Vec::new();
    for i in 0..profile.len() {
        let (p, q) = (profile[i], profile[(i + 1) % profile.len()]);
        for j in 0..n_phi {
            for t in [
                [at(p, j), at(q, j), at(q, j + 1)],
                [at(p, j), at(q, j + 1), at(p, j + 1)],
            ] {
                if area2(&t) > 1e-18 {
                    out.push(t);
                }
            }
        }
    }
    out
}

/// An open spherical shell (outer radius ro, inner ri) whose polar cap of half-angle
/// `open` around +x is cut away: a rigid cup, as a closed surface.
fn open_shell(ro: f64, ri: f64, open: f64, n_theta: usize, n_phi: usize) -> Vec<[[f64; 3]; 3]> {
    let mut prof = Vec::new();
    for i in 0..=n_theta {
        let th = open + (PI - open) * i as f64 / n_theta as f64;
        prof.push([ro * th.cos(), ro * th.sin()]);
    }
    for i in (0..=n_theta).rev() {
        let th = open + (PI - open) * i as f64 / n_theta as f64;
        prof.push([ri * th.cos(), ri * th.sin()]);
    }
    revolve(&prof, n_phi)
}

/// The thin-walled cavity with the source inside (issue 14): a rigid cup of 4 mm outer
/// radius, 0.5 mm wall, open over 60° around +x, the monopole 1 mm off its centre, at
/// 40 kHz. On three grids of ratio √2 (wall 1.25 to 2.5 cells) the successive far-field
/// differences fall at an observed order ≥ 1.5; the near-ear source is inside a cavity
/// whose wall is doubled where it is thinner than two cells.
#[test]
fn source_in_thin_walled_cavity_converges_at_order_above_1_5() {
    let f = 40e3;
    let (ro, ri) = (4e-3, 3.5e-3);
    let surface = open_shell(ro, ri, PI / 3.0, 48, 96);
    let x0 = [-1e-3, 0.3e-3, 0.0];
    let (_, dirs) = polar_dirs(19);
    // the x–z plane and the x–y plane
    let mut dirs2 = dirs.clone();
    dirs2.extend(dirs.iter().map(|d| [d[2], d[0], 0.0]));
    let mut far = Vec::new();
    for h in [0.4e-3, 0.4e-3 / 2f64.sqrt(), 0.2e-3] {
        let (u, geo, grid, _) = cut_far_field(
            &surface,
            [-ro; 3],
            [ro; 3],
            x0,
            h,
            f,
            CutParams::default(),
            &SolverParams::default(),
            &dirs2,
        );
        eprintln!(
            "h {:.3} mm: cells {:?}, cut cells {}, extra copies {}",
            h * 1e3,
            grid.n,
            geo.cut_cells,
            geo.extra()
        );
        far.push(u);
    }
    let (d1, d2) = (rel_l2(&far[0], &far[1]), rel_l2(&far[1], &far[2]));
    let order = (d1 / d2).ln() / 2f64.sqrt().ln();
    eprintln!("successive differences {d1:.3e}, {d2:.3e}: observed order {order:.2}");
    assert!(order >= 1.5, "observed order {order:.2}");
    // The default Krylov tolerance leaves an algebraic error far below the discretisation
    // error: the coarsest grid solved to 10⁻¹⁰ differs from its default solve by less
    // than a twentieth of the finest step's difference d2.
    let mut tight = SolverParams::default();
    tight.krylov.tol = 1e-10;
    let (exact, ..) = cut_far_field(
        &surface,
        [-ro; 3],
        [ro; 3],
        x0,
        0.4e-3,
        f,
        CutParams::default(),
        &tight,
        &dirs2,
    );
    let algebraic = rel_l2(&far[0], &exact);
    eprintln!("algebraic error at the default tolerance {algebraic:.3e} (d2 {d2:.3e})");
    assert!(
        algebraic < d2 / 20.0,
        "algebraic {algebraic:.3e} vs d2 {d2:.3e}"
    );
    // the cup radiates mostly through its opening (+x)
    let gain = |d: [f64; 3]| {
        let i = dirs2
            .iter()
            .position(|q| (q[0] - d[0]).abs() + (q[1] - d[1]).abs() + (q[2] - d[2]).abs() < 1e-9)
            .unwrap();
        far[2][i].norm()
    };
    assert!(gain([1.0, 0.0, 0.0]) > 1.5 * gain([-1.0, 0.0, 0.0]));
}

/// `solve_from`: started from a converged solution it stops within a few iterations
/// (the guess is used), and reaches the zero-start solve's far field to the solver
/// tolerance; a guess of the wrong length is refused.
#[test]
fn solve_from_a_converged_guess_stops_early_at_the_same_solution() {
    let f = 40e3;
    let k = 2.0 * PI * f / SPEED_OF_SOUND;
    let a = 3.0 / k;
    let surface = icosphere([0.0; 3], a, 4, false);
    let x0 = [0.0, 0.0, 1.5 * a];
    let h = SPEED_OF_SOUND / f / 6.0;
    let mut grid = grid_around([-a, -a, -a], [a, a, 1.5 * a], h, f);
    let geo = CutGeometry::new(&grid, &surface, CutParams::default()).unwrap();
    grid.tissue.copy_from_slice(&geo.solid);
    let solver = SolverParams::default();
    let cold = cutcell::solve(&grid, &geo, k, x0, &solver, &mut |_, _| {}).unwrap();
    let warm =
        cutcell::solve_from(&grid, &geo, k, x0, &solver, Some(&cold.u), &mut |_, _| {}).unwrap();
    eprintln!(
        "iterations from zero {}, from the converged solution {}",
        cold.info.iterations, warm.info.iterations
    );
    assert!(cold.info.iterations > 20, "{}", cold.info.iterations);
    assert!(
        warm.info.iterations * 4 <= cold.info.iterations,
        "from the solution: {} iterations, from zero: {}",
        warm.info.iterations,
        cold.info.iterations
    );
    let (_, dirs) = polar_dirs(19);
    let cut = Cutoff::for_grid(&grid, [-a, -a, -a], [a, a, 1.5 * a], h).unwrap();
    let ff = |u: &[Complex64]| FarField::new(&grid, u, k, &cut).unwrap().eval_many(&dirs);
    let e = rel_l2(&ff(&warm.u), &ff(&cold.u));
    assert!(e < 1e-3, "far fields differ by {e:.2e}");
    let short = vec![Complex64::new(0.0, 0.0); 3];
    assert!(
        cutcell::solve_from(&grid, &geo, k, x0, &solver, Some(&short), &mut |_, _| {}).is_err()
    );
}

/// A coarse level of the preconditioner is made of its children's cut cells (their level
/// set and moments mapped, nothing integrated again): it must be the level cut directly
/// on the coarse grid with twice the sub-cells, the same sub-lattice. Thin closed shell,
/// so that pieces, copies and constraints all occur.
#[test]
fn coarse_level_made_of_its_children_is_the_level_cut_directly() {
    let f = 40e3;
    let (surface, ro, h) = thin_shell(f);
    let grid = grid_around([-ro; 3], [ro; 3], h, f);
    let fine = CutGeometry::new(&grid, &surface, CutParams::default()).unwrap();
    let coarse_grid = grid
        .coarsened()
        .expect("the test grid has even cells per axis");
    let made = fine.recut(&coarse_grid).unwrap();
    let direct = CutGeometry::new(
        &coarse_grid,
        &surface,
        CutParams {
            subdivisions: 2 * CutParams::default().subdivisions,
            ..CutParams::default()
        },
    )
    .unwrap();
    assert!(
        direct.cut_cells > 100 && direct.extra() > 10,
        "{} cut cells, {} copies",
        direct.cut_cells,
        direct.extra()
    );
    assert_eq!(made.cut_cells, direct.cut_cells);
    assert_eq!(made.solid, direct.solid);
    assert_eq!(made.active, direct.active);
    assert_eq!(made.extra_node, direct.extra_node);
    assert_eq!(made.constraints.len(), direct.constraints.len());
    assert_eq!(made.specials.len(), direct.specials.len());
    let mut worst = 0f64;
    for (a, b) in made.specials.iter().zip(&direct.specials) {
        assert_eq!(a.cell, b.cell);
        assert_eq!(a.pieces.len(), b.pieces.len(), "cell {}", a.cell);
        for (p, q) in a.pieces.iter().zip(&b.pieces) {
            assert_eq!(p.dofs, q.dofs, "cell {}", a.cell);
            worst = worst.max((p.air_fraction - q.air_fraction).abs());
            for i in 0..p.moments.len() {
                worst = worst.max((p.moments[i] - q.moments[i]).abs());
            }
        }
    }
    eprintln!("largest moment difference {worst:.2e}");
    // the two sum the same few hundred clipped tetrahedra per cell (each exact to
    // ~1e-15, signed Grundmann–Möller weights) in other frames and orders; a wrong map
    // or a piece given to the wrong coarse piece moves a moment by ≥ 1e-4
    assert!(worst < 1e-12, "moments differ by {worst:.2e}");
}
