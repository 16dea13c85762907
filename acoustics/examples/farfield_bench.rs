//! Far-field evaluation cost: the per-direction sum ([`FarField::eval`] per direction,
//! what `eval_many` did before the separable sum) against [`FarField::eval_many`] on the
//! 5° azimuth/elevation cell centres the beampattern code uses, on a free-space grid
//! with the ear's layout (margin 6 cells, cutoff 1 cell outside the object box).
//! The nodal field is the exact monopole e^{ikr}/(4πr) unless `SOLVE=1`, which solves
//! (and reports the solve time).
//! `cargo run --release -p acoustics --example farfield_bench -- [ppw] [half-size/λ] [reps]`
mod common;
use acoustics::farfield::{direction, Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec};
use acoustics::helmholtz::{solve, SolverParams};
use acoustics::source::Source;
use num_complex::Complex64;
use pinna_util::median;
use std::f64::consts::PI;
use std::time::Instant;

/// CPU seconds (user + system, all threads) of this process so far, from /proc/self/stat
/// (10 ms ticks); wall times on a shared machine are upper bounds, this is the work.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, r)| r.split_whitespace().collect())
        .unwrap_or_default();
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    let args = common::numeric_args();
    let ppw = args.first().copied().unwrap_or(15.0);
    let half = args.get(1).copied().unwrap_or(1.5);
    let reps = args.get(2).copied().unwrap_or(3.0) as usize;
    let f = 80e3;
    let common::CubeCase { k, h, l, .. } = common::CubeCase::new(f, ppw, half);
    let spec = GridSpec::new([-l; 3], [l; 3], h, 6.0 * h, f);
    let grid = Grid::new(&spec).unwrap();
    let x0 = [0.1 * h, 0.2 * h, 0.3 * h + 0.25 * l];
    let m = grid.nodes();
    let (u, solve_s) = if std::env::var("SOLVE").is_ok_and(|v| v == "1") {
        let t = Instant::now();
        let sol = solve(
            &grid,
            k,
            &Source::Monopole(x0),
            &SolverParams::default(),
            &mut |_, _| {},
        )
        .unwrap();
        (sol.u, Some(t.elapsed().as_secs_f64()))
    } else {
        let mut u = vec![Complex64::new(0.0, 0.0); m[0] * m[1] * m[2]];
        for kk in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    u[grid.node_index(i, j, kk)] =
                        common::monopole(grid.node_position(i, j, kk), x0, k);
                }
            }
        }
        (u, None)
    };
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], h).unwrap();
    // 5° cells, centres as lobes::AzElGrid::with_step_degrees(5.0)
    let (n_az, n_el) = (72, 36);
    let dirs: Vec<[f64; 3]> = (0..n_el)
        .flat_map(|row| {
            (0..n_az).map(move |col| {
                direction(
                    -PI + (col as f64 + 0.5) * 2.0 * PI / n_az as f64,
                    -PI / 2.0 + (row as f64 + 0.5) * PI / n_el as f64,
                )
            })
        })
        .collect();
    // SKIP_OLD=1: the per-direction sum only once (for the comparison), not timed per rep
    // SKIP_OLD=2: not at all (profiling eval_many)
    let skip_old = std::env::var("SKIP_OLD").is_ok_and(|v| v == "1" || v == "2");
    let no_old = std::env::var("SKIP_OLD").is_ok_and(|v| v == "2");
    let (mut t_new, mut t_old, mut t_fast) = (vec![], vec![], vec![]);
    let (mut c_new, mut c_old, mut c_fast) = (vec![], vec![], vec![]);
    let mut ff = None;
    let (mut old, mut fast) = (vec![], vec![]);
    for _ in 0..reps {
        let (t, c) = (Instant::now(), cpu_seconds());
        ff = Some(FarField::new(&grid, &u, k, &cut).unwrap());
        t_new.push(t.elapsed().as_secs_f64());
        c_new.push(cpu_seconds() - c);
        let ff = ff.as_ref().unwrap();
        if !skip_old || (old.is_empty() && !no_old) {
            let (t, c) = (Instant::now(), cpu_seconds());
            old = dirs.iter().map(|&d| ff.eval(d)).collect::<Vec<_>>();
            t_old.push(t.elapsed().as_secs_f64());
            c_old.push(cpu_seconds() - c);
        }
        let (t, c) = (Instant::now(), cpu_seconds());
        fast = ff.eval_many(&dirs);
        t_fast.push(t.elapsed().as_secs_f64());
        c_fast.push(cpu_seconds() - c);
    }
    let ff = ff.unwrap();
    if old.is_empty() {
        old = fast.clone();
        t_old.push(f64::NAN);
        c_old.push(f64::NAN);
    }
    let vmax = old.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let diff = old
        .iter()
        .zip(&fast)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
        / vmax;
    // direct sum (one sin/cos per point) on every 97th direction
    let mut diff_direct: f64 = 0.0;
    for i in (0..dirs.len()).step_by(97) {
        let vd = ff.eval_direct(dirs[i]);
        diff_direct = diff_direct.max((fast[i] - vd).norm() / vmax);
    }
    let mut err: f64 = 0.0;
    for (d, v) in dirs.iter().zip(&fast) {
        let ex = Complex64::from_polar(
            1.0 / (4.0 * PI),
            -k * (d[0] * x0[0] + d[1] * x0[1] + d[2] * x0[2]),
        );
        err = err.max((v - ex).norm() / ex.norm());
    }
    println!(
        "ppw {ppw} cells {:?} nodes {} points {} directions {} threads {} | wall (cpu) s: new {:.3} ({:.2}) | per-direction eval {:.3} ({:.2}) | eval_many {:.3} ({:.2}) | x{:.0} | max diff vs eval {:.2e} vs direct {:.2e} (of max |u∞|) | vs exact monopole {:.2e}{}",
        grid.n,
        m[0] * m[1] * m[2],
        ff.points.len(),
        dirs.len(),
        rayon::current_num_threads(),
        median(t_new),
        median(c_new),
        median(t_old.clone()),
        median(c_old),
        median(t_fast.clone()),
        median(c_fast),
        median(t_old) / median(t_fast),
        diff,
        diff_direct,
        err,
        solve_s.map(|s| format!(" | solve {s:.1} s")).unwrap_or_default()
    );
}
