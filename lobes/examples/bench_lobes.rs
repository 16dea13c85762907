//! Timing of lobes + measures for 5 frequencies on a 1° azimuth/elevation grid
//! (64 800 directions), issue 6's benchmark (goal < 50 ms).
//!
//! `cargo run --release -p lobes --example bench_lobes [repeats]`
//!
//! The pattern per frequency: a mainlobe, three sidelobes whose positions move with
//! frequency, and a smooth ripple floor, so that every stage (components, local maxima,
//! dominant sidelobe, sensitivities, overlaps) does real work. Timed: `analyse` (all
//! frequencies: validation, normalisation, regions, dominant sidelobe, sensitivities,
//! strong-sidelobe test) + both adjacent-overlap series. Not timed: building the grid and
//! the synthetic pattern. Prints the median and minimum over the repeats.

use lobes::grid::{AzElGrid, Direction, SphericalGrid};
use lobes::lobe::{analyse, LobeParams};
use std::time::Instant;

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(21);
    let g = AzElGrid::with_step_degrees(1.0).expect("1° grid");
    let n = g.len();
    let centres: Vec<[f64; 3]> = (0..n).map(|i| g.centre(i).to_unit()).collect();
    let mut gains = Vec::with_capacity(5 * n);
    for f in 0..5 {
        let ff = f as f64;
        let lobes = [
            (Direction::from_degrees(10.0, 5.0), 40.0 + 5.0 * ff, 1.0),
            (Direction::from_degrees(60.0 + 8.0 * ff, 30.0), 60.0, 0.5),
            (Direction::from_degrees(-30.0, -20.0 - 5.0 * ff), 80.0, 0.35),
            (Direction::from_degrees(150.0, 50.0 - 4.0 * ff), 30.0, 0.25),
        ];
        let lobes: Vec<([f64; 3], f64, f64)> = lobes
            .iter()
            .map(|(d, k, a)| (d.to_unit(), *k, *a))
            .collect();
        for (i, u) in centres.iter().enumerate() {
            let mut v = 0.02 * (1.0 + (7.0 * u[0] + 3.0 * ff).sin() * (5.0 * u[1]).cos());
            for (mu, k, a) in &lobes {
                v += a * (k * (mu[0] * u[0] + mu[1] * u[1] + mu[2] * u[2] - 1.0)).exp();
            }
            let _ = i;
            gains.push(v);
        }
    }
    let params = LobeParams::default();
    let w = g.solid_angles();
    let mut times = Vec::with_capacity(repeats);
    let mut check = 0.0;
    for _ in 0..repeats {
        let t = Instant::now();
        let an = analyse(&g, &gains, 5, &params).expect("analysis");
        let (_, m) = an.mainlobe_overlaps(&w).expect("mainlobe overlaps");
        let (_, s) = an.sidelobe_overlaps(&w).expect("sidelobe overlaps");
        times.push(t.elapsed().as_secs_f64());
        check = m + s + an.mean_mainlobe_sensitivity;
    }
    times.sort_by(f64::total_cmp);
    println!(
        "lobes + measures, 5 frequencies, {} ({} directions): median {:.2} ms, min {:.2} ms over {repeats} runs (checksum {check:.6})",
        g.describe(),
        n,
        1e3 * times[times.len() / 2],
        1e3 * times[0]
    );
}
