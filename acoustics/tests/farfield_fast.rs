//! The separable far-field sum of `FarField::eval_many` against the direct sum
//! (`eval_direct`: one e^{−ik x̂·y} per point) on random data, with and without a baffle,
//! and against the exact far field e^{−ik x̂·x₀}/(4π) of a free monopole; the result's
//! independence of the thread count.
use std::f64::consts::PI;

use acoustics::farfield::{direction, Cutoff, FarField};
use acoustics::grid::{Face, Grid, GridSpec};
use acoustics::voxelize::fill_sphere;
use num_complex::Complex64;

const C: f64 = 343.0;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
}

/// Cell centres of an azimuth/elevation grid of `step_deg` cells, row-major from the
/// south pole (as `lobes::AzElGrid`).
fn azel(step_deg: usize) -> Vec<[f64; 3]> {
    let (n_az, n_el) = (360 / step_deg, 180 / step_deg);
    (0..n_el)
        .flat_map(|row| {
            (0..n_az).map(move |col| {
                direction(
                    -PI + (col as f64 + 0.5) * 2.0 * PI / n_az as f64,
                    -PI / 2.0 + (row as f64 + 0.5) * PI / n_el as f64,
                )
            })
        })
        .collect()
}

/// Unit vectors with no shared component.
fn random_directions(n: usize, mut seed: u64) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            let v = [lcg(&mut seed), lcg(&mut seed), lcg(&mut seed)];
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / r, v[1] / r, v[2] / r]
        })
        .collect()
}

/// A 40 kHz grid at `ppw` around a box of half-side `half` wavelengths, a sphere of
/// tissue inside, the cutoff one cell outside the box; `rigid_low_z` makes z = −l a baffle.
fn scene(ppw: f64, half: f64, rigid_low_z: bool) -> (Grid, Cutoff, f64, f64) {
    let lambda = C / 40e3;
    let h = lambda / ppw;
    let l = half * lambda;
    let mut spec = GridSpec::new([-l; 3], [l; 3], h, 6.0 * h, 40e3);
    if rigid_low_z {
        spec.faces[2][0] = Face::Rigid;
    }
    let mut grid = Grid::new(&spec).unwrap();
    fill_sphere(&mut grid, [0.1 * l, 0.0, 0.2 * l], 0.5 * l);
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], h).unwrap();
    (grid, cut, 2.0 * PI / lambda, l)
}

fn random_field(grid: &Grid, mut seed: u64) -> Vec<Complex64> {
    let m = grid.nodes();
    (0..m[0] * m[1] * m[2])
        .map(|_| Complex64::new(lcg(&mut seed), lcg(&mut seed)))
        .collect()
}

/// max |a − b| / max |b|
fn rel_diff(a: &[Complex64], b: &[Complex64]) -> f64 {
    let m = b.iter().map(|v| v.norm()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max)
        / m
}

fn check_against_direct(ff: &FarField, dirs: &[[f64; 3]], what: &str) {
    let fast = ff.eval_many(dirs);
    let direct: Vec<Complex64> = dirs.iter().map(|&d| ff.eval_direct(d)).collect();
    let e = rel_diff(&fast, &direct);
    eprintln!(
        "{what}: {} directions, eval_many vs direct {e:.2e}",
        dirs.len()
    );
    assert!(e < 1e-11, "{what}: eval_many vs eval_direct {e:.3e}");
}

#[test]
fn separable_sum_matches_direct_sum_on_random_data() {
    let (grid, cut, k, _) = scene(6.0, 0.6, false);
    let ff = FarField::new(&grid, &random_field(&grid, 7), k, &cut).unwrap();
    assert!(ff.points.len() > 10_000, "{} points", ff.points.len());
    check_against_direct(&ff, &azel(10), "az/el 10°");
    // a polar cut in the x–z plane shares x̂_y = 0
    let cut_xz: Vec<[f64; 3]> = (0..=36)
        .map(|t| {
            let th = PI * t as f64 / 36.0;
            [th.sin(), 0.0, th.cos()]
        })
        .collect();
    check_against_direct(&ff, &cut_xz, "x–z polar cut");
    // nothing shared: the per-direction path
    check_against_direct(&ff, &random_directions(40, 3), "random directions");
    // single-direction eval agrees with the batch
    let dirs = azel(30);
    let many = ff.eval_many(&dirs);
    let one: Vec<Complex64> = dirs.iter().map(|&d| ff.eval(d)).collect();
    assert!(rel_diff(&many, &one) < 1e-11);
}

#[test]
fn separable_sum_matches_direct_sum_with_a_baffle() {
    let (grid, cut, k, _) = scene(6.0, 0.6, true);
    let ff = FarField::new(&grid, &random_field(&grid, 11), k, &cut).unwrap();
    assert!(ff.mirror.is_some());
    check_against_direct(&ff, &azel(10), "baffle, az/el 10°");
    check_against_direct(&ff, &random_directions(20, 5), "baffle, random directions");
}

/// The exact free-space monopole e^{ikr}/(4πr) sampled at the nodes: its far field is
/// e^{−ik x̂·x₀}/(4π) up to the trilinear interpolation error.
#[test]
fn exact_monopole_far_field_on_a_5_degree_grid() {
    let mut errs = Vec::new();
    for ppw in [8.0, 16.0] {
        let (mut grid, _, k, l) = scene(ppw, 0.5, false);
        grid.tissue.iter_mut().for_each(|t| *t = false);
        let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], grid.h).unwrap();
        let x0 = [0.013 * l, -0.021 * l, 0.3 * l];
        let m = grid.nodes();
        let mut u = vec![Complex64::new(0.0, 0.0); m[0] * m[1] * m[2]];
        for kk in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    let p = grid.node_position(i, j, kk);
                    let r =
                        ((p[0] - x0[0]).powi(2) + (p[1] - x0[1]).powi(2) + (p[2] - x0[2]).powi(2))
                            .sqrt();
                    u[grid.node_index(i, j, kk)] =
                        Complex64::from_polar(1.0 / (4.0 * PI * r), k * r);
                }
            }
        }
        let ff = FarField::new(&grid, &u, k, &cut).unwrap();
        let dirs = azel(5);
        let fast = ff.eval_many(&dirs);
        let exact: Vec<Complex64> = dirs
            .iter()
            .map(|d| {
                Complex64::from_polar(
                    1.0 / (4.0 * PI),
                    -k * (d[0] * x0[0] + d[1] * x0[1] + d[2] * x0[2]),
                )
            })
            .collect();
        let e = rel_diff(&fast, &exact);
        // the direct sum on every 37th direction
        let sub: Vec<usize> = (0..dirs.len()).step_by(37).collect();
        let direct: Vec<Complex64> = sub.iter().map(|&i| ff.eval_direct(dirs[i])).collect();
        let fast_sub: Vec<Complex64> = sub.iter().map(|&i| fast[i]).collect();
        let ed = rel_diff(&fast_sub, &direct);
        eprintln!("ppw {ppw}: vs exact {e:.3e}, vs direct {ed:.2e}");
        assert!(ed < 1e-11, "ppw {ppw}: eval_many vs eval_direct {ed:.3e}");
        errs.push(e);
    }
    let rate = (errs[0] / errs[1]).log2();
    eprintln!("monopole far-field errors {errs:?}, rate {rate:.2}");
    assert!(errs[1] < 0.025, "far-field error at 16 ppw {}", errs[1]);
    assert!(rate > 1.6, "far-field error rate {rate:.2} (trilinear: 2)");
}

#[test]
fn eval_many_is_independent_of_the_thread_count() {
    let (grid, cut, k, _) = scene(6.0, 0.6, true);
    let ff = FarField::new(&grid, &random_field(&grid, 13), k, &cut).unwrap();
    let mut dirs = azel(10);
    dirs.extend(random_directions(5, 9));
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| ff.eval_many(&dirs))
    };
    let one = run(1);
    for threads in [2, 3, 7] {
        let v = run(threads);
        assert!(
            one.iter()
                .zip(&v)
                .all(|(a, b)| a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits()),
            "{threads} threads differ from 1"
        );
    }
}

/// The quadrature points are the Gauss points of the air cells where ∇χ ≠ 0, with
/// weight·∇χ equal to the bit to `Cutoff::eval` at the point (the per-axis tables of
/// `FarField::new` change nothing).
#[test]
fn quadrature_points_carry_the_cutoff_gradient() {
    for rigid in [false, true] {
        let (grid, cut, k, _) = scene(6.0, 0.6, rigid);
        let ff = FarField::new(&grid, &random_field(&grid, 17), k, &cut).unwrap();
        let wq = grid.h.powi(3) / 8.0;
        for (y, wg) in ff.points.iter().zip(&ff.wgrad_chi) {
            let (_, g) = cut.eval(*y);
            assert_eq!(*wg, [g[0] * wq, g[1] * wq, g[2] * wq], "at {y:?}");
        }
        let gs = 0.5 / 3f64.sqrt();
        let gp = [0.5 - gs, 0.5 + gs];
        let n = grid.n;
        let mut count = 0;
        for c in 0..n[0] * n[1] * n[2] {
            if grid.tissue[c] {
                continue;
            }
            let p0 = grid.node_position(c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1]));
            for d in 0..8 {
                let t = [gp[d & 1], gp[(d >> 1) & 1], gp[d >> 2]];
                let y = [0, 1, 2].map(|a| p0[a] + grid.h * t[a]);
                if cut.eval(y).1.iter().any(|&v| v != 0.0) {
                    count += 1;
                }
            }
        }
        assert_eq!(ff.points.len(), count, "rigid face: {rigid}");
    }
}
