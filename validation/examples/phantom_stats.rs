//! Prints the phantom's key numbers and the generation time (median of runs):
//! `cargo run --release -p validation --example phantom_stats -- 0.1 5`.
fn main() {
    let h_mm: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.25);
    let runs: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let params = validation::phantom::PhantomParams {
        voxel_size_m: h_mm * 1e-3,
        ..Default::default()
    };
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs {
        let t0 = std::time::Instant::now();
        let p = validation::phantom::generate(&params).expect("phantom");
        times.push(t0.elapsed().as_secs_f64());
        last = Some(p);
    }
    let p = last.expect("at least one run");
    times.sort_by(f64::total_cmp);
    let counts = p.volume.label_counts();
    println!(
        "voxel {h_mm} mm: dims {:?}, tissue {} landmark {} voxels, {} nodes, {} elements",
        p.volume.dims,
        counts[1],
        counts[2],
        p.mesh.node_count(),
        p.mesh.element_count()
    );
    println!(
        "generation: median {:.3} s over {runs} runs (all: {times:.3?})",
        times[times.len() / 2]
    );
    println!(
        "dots {} (voxels min {}), ct landmarks {}",
        p.dots.len(),
        p.dots.iter().map(|d| d.voxels).min().unwrap_or(0),
        p.ct_landmarks.len()
    );
    println!(
        "max edge strain per instant {:?}",
        p.truth
            .max_edge_strain
            .iter()
            .map(|s| (s * 1e4).round() / 1e4)
            .collect::<Vec<_>>()
    );
    println!(
        "tip displacement mm {:?}",
        p.truth
            .tip_displacement_m
            .iter()
            .map(|s| (s * 1e4).round() / 10.0)
            .collect::<Vec<_>>()
    );
    let per_frame: Vec<usize> = (0..params.instants)
        .map(|f| p.observations.iter().filter(|o| o.frame == f).count())
        .collect();
    println!("observations per frame {per_frame:?}");
}
