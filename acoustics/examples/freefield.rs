//! Free-space monopole vs the exact e^{ikr}/(4πr): near-field error in the physical
//! region (measures PML reflection + dispersion) and far field vs e^{−ik x̂·x₀}/(4π).
//! `cargo run --release -p acoustics --example freefield -- [ppw] [kL] [R] [m]`
mod common;
use acoustics::farfield::{Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec};
use acoustics::helmholtz::{solve, SolverParams};
use acoustics::source::Source;
use num_complex::Complex64;
use std::f64::consts::PI;

fn main() {
    let args = common::numeric_args();
    let ppw = args.first().copied().unwrap_or(12.0);
    let half = args.get(1).copied().unwrap_or(1.0); // object half-size in wavelengths
    let refl = args.get(2).copied().unwrap_or(1e-4);
    let deg = args.get(3).copied().unwrap_or(2.0);
    let f = 40e3;
    let common::CubeCase { lambda, k, h, l } = common::CubeCase::new(f, ppw, half);
    let mut spec = GridSpec::new([-l; 3], [l; 3], h, 0.5 * lambda, f);
    spec.pml.reflection = refl;
    spec.pml.degree = deg;
    let grid = Grid::new(&spec).unwrap();
    let off = std::env::var("OFFSET")
        .ok()
        .map(|v| v.parse::<f64>().unwrap())
        .unwrap_or(0.0)
        * lambda;
    let x0 = [0.1 * h, 0.2 * h, 0.3 * h + off];
    let mut params = SolverParams::default();
    if let Ok(b) = std::env::var("BLEND") {
        params.blend = b.parse().unwrap();
    }
    let sol = solve(&grid, k, &Source::Monopole(x0), &params, &mut |_, _| {}).unwrap();
    // near field error for |x − x0| > λ/2 in the physical region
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
                let r = ((p[0] - x0[0]).powi(2) + (p[1] - x0[1]).powi(2) + (p[2] - x0[2]).powi(2))
                    .sqrt();
                if r < 0.5 * lambda {
                    continue;
                }
                let ex = common::monopole(p, x0, k);
                let v = sol.u[grid.node_index(i, j, kk)];
                e2 += (v - ex).norm_sqr();
                n2 += ex.norm_sqr();
            }
        }
    }
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], 0.0).unwrap();
    let ff = FarField::new(&grid, &sol.u, k, &cut).unwrap();
    let mut fe: f64 = 0.0;
    let mut fdb: f64 = 0.0;
    for t in 0..=12 {
        let th = PI * t as f64 / 12.0;
        let d = [th.sin(), 0.0, th.cos()];
        let ex = Complex64::from_polar(
            1.0 / (4.0 * PI),
            -k * (d[0] * x0[0] + d[1] * x0[1] + d[2] * x0[2]),
        );
        let v = ff.eval(d);
        fe = fe.max((v - ex).norm() / ex.norm());
        fdb = fdb.max((20.0 * (v.norm() / ex.norm()).log10()).abs());
    }
    let dirs = common::grid_10deg();
    let tf = std::time::Instant::now();
    let _ = ff.eval_many(&dirs);
    eprintln!(
        "far field: {} directions x {} points in {:.2} s",
        dirs.len(),
        ff.points.len(),
        tf.elapsed().as_secs_f64()
    );
    println!(
        "ppw {ppw} cells {:?} pml {} R {refl:e} m {deg} unknowns {} iters {} setup {:.2}s solve {:.2}s | near-field rel L2 err {:.3e} | far-field max rel err {:.3e} max |dB| {:.3} ({} pts)",
        grid.n, grid.pml_cells[0][0], sol.info.unknowns, sol.info.iterations, sol.info.setup_seconds, sol.info.solve_seconds,
        (e2 / n2).sqrt(), fe, fdb, ff.points.len()
    );
}
