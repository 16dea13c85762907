//! Benchmark: the SonoTraceLab bat-head STL (../shared/data, read in place) at one
//! frequency. Source: 1 mm above the top of the head's bounding box (in air; not an ear
//! canal — this measures time and memory).
//! `cargo run --release -p acoustics --example bathead -- [freq_hz] [ppw] [restart] [shift] [omega] [steps] [bits]`
//! (a third number m > 0 solves with FGMRES(m), −s with IDR(s), 0 with BiCGStab, none
//! with the default IDR(4); a fourth
//! sets the preconditioner's shift β, a fifth the Jacobi damping ω, a sixth the pre- and
//! post-smoothing steps, a seventh 64 runs the V-cycle in f64 instead of f32).
mod common;
use acoustics::farfield::{Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec};
use acoustics::helmholtz::{solve, SolverParams};
use acoustics::source::Source;
use acoustics::voxelize::{fill_triangles_parity, read_binary_stl};
use std::time::Instant;

fn main() {
    let args = common::numeric_args();
    let f = args.first().copied().unwrap_or(80e3);
    let ppw = args.get(1).copied().unwrap_or(12.0);
    let mut params = SolverParams::default();
    match args.get(2) {
        Some(&m) if m > 0.0 => params.krylov.method = acoustics::krylov::Method::Fgmres(m as usize),
        Some(&s) if s < 0.0 => params.krylov.method = acoustics::krylov::Method::Idrs(-s as usize),
        Some(_) => params.krylov.method = acoustics::krylov::Method::BiCgStab,
        None => {}
    }
    if let Some(&beta) = args.get(3) {
        params.shift = beta;
    }
    if let Some(&omega) = args.get(4) {
        params.mg.omega = omega;
    }
    if let Some(&steps) = args.get(5) {
        (params.mg.pre, params.mg.post) = (steps as usize, steps as usize);
    }
    if let Some(&bits) = args.get(6) {
        params.mg.single_precision = bits != 64.0;
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/bat-head-sonotracelab.stl");
    if !path.exists() {
        eprintln!(
            "skipped: the bat-head STL {} is absent (read in place from ../shared/data beside the workspace, whose README forbids copies in the repository)",
            path.display()
        );
        return;
    }
    let t0 = Instant::now();
    let tris = read_binary_stl(&path, 1e-3).unwrap();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for t in &tris {
        for p in t {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
    }
    let src = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2] + 1e-3];
    let mut omax = hi;
    omax[2] = src[2];
    let lambda = 343.0 / f;
    let h = lambda / ppw;
    let spec = GridSpec::new(lo, omax, h, (0.3 * lambda).max(6.0 * h), f);
    let mut grid = Grid::new(&spec).unwrap();
    let tissue = fill_triangles_parity(&mut grid, &tris);
    let t_vox = t0.elapsed().as_secs_f64();
    let k = 2.0 * std::f64::consts::PI / lambda;
    let mut last = 0;
    let sol = solve(&grid, k, &Source::Monopole(src), &params, &mut |it, r| {
        if it >= last + 20 {
            last = it;
            eprintln!("  iteration {it} residual {r:.2e}");
        }
    })
    .unwrap();
    let t1 = Instant::now();
    let cut = Cutoff::for_grid(&grid, lo, omax, h).unwrap();
    let ff = FarField::new(&grid, &sol.u, k, &cut).unwrap();
    let dirs = common::grid_10deg();
    let v = ff.eval_many(&dirs);
    let t_ff = t1.elapsed().as_secs_f64();
    let mx = v.iter().map(|z| z.norm()).fold(0.0, f64::max);
    println!(
        "bat head {} triangles, f {f} Hz, ppw {ppw}, h {:.3} mm, cells {:?}, tissue cells {tissue}, unknowns {}, iterations {}, residual {:.1e}, voxelise {:.1}s, setup {:.1}s, solve {:.1}s, far field ({} dirs, {} pts) {:.1}s, max|u∞| {mx:.3e}, estimate {:.2} GiB, stencil classes (operator, levels) {:?}",
        tris.len(), h * 1e3, grid.n, sol.info.unknowns, sol.info.iterations, sol.info.residual, t_vox, sol.info.setup_seconds, sol.info.solve_seconds, dirs.len(), ff.points.len(), t_ff,
        grid.memory_estimate() as f64 / (1u64 << 30) as f64,
        sol.info.stencil_classes
    );
}
