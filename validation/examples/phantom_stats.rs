//! Prints the phantom's key numbers: `cargo run --release -p validation --example phantom_stats -- 0.25`.
fn main() {
    let h_mm: f64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0.25);
    let params = validation::phantom::PhantomParams { voxel_size_m: h_mm * 1e-3, ..Default::default() };
    let t0 = std::time::Instant::now();
    let p = validation::phantom::generate(&params).expect("phantom");
    let secs = t0.elapsed().as_secs_f64();
    let counts = p.volume.label_counts();
    println!("voxel {h_mm} mm: dims {:?}, tissue {} landmark {} voxels, {} nodes, {} elements, {:.2} s", p.volume.dims, counts[1], counts[2], p.mesh.node_count(), p.mesh.element_count(), secs);
    println!("dots {} (voxels min {}), ct landmarks {}", p.dots.len(), p.dots.iter().map(|d| d.voxels).min().unwrap(), p.ct_landmarks.len());
    println!("max edge strain per instant {:?}", p.truth.max_edge_strain.iter().map(|s| (s * 1e4).round() / 1e4).collect::<Vec<_>>());
    println!("tip displacement mm {:?}", p.truth.tip_displacement_m.iter().map(|s| (s * 1e4).round() / 10.0).collect::<Vec<_>>());
    for f in 0..params.instants {
        println!("frame {f}: {} observations", p.observations.iter().filter(|o| o.frame == f).count());
    }
}
