//! Benchmarks of issue 2's readers (release):
//! `cargo run --release -p deform --example bench_volume_io -- [runs]`
//!
//! 1. a 500-slice 512 × 512 16-bit PNG stack (written once to a temporary folder):
//!    time to read it into labels;
//! 2. voxelising `../shared/data/bat-head-sonotracelab.stl` at 0.1 mm (read + voxelise).
//!
//! Prints each run and the median.

use deform::volume_io::{slices, triangles, voxelize};
use pinna_util::median;
use std::time::Instant;

fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let dir = std::env::temp_dir().join("pinna-bench-slices");
    let (n, w) = (500usize, 512usize);
    if slices::slice_files(&dir).map(|f| f.len()).unwrap_or(0) != n {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for k in 0..n {
            // A sphere-ish gray phantom: air 1000, tissue 20000, a landmark blob 50000.
            let px: Vec<u16> = (0..w * w)
                .map(|ij| {
                    let (x, y) = ((ij % w) as f64 - 256.0, (ij / w) as f64 - 256.0);
                    let z = k as f64 - 250.0;
                    let r = (x * x + y * y + z * z).sqrt();
                    if r < 30.0 {
                        50000
                    } else if r < 200.0 {
                        20000 + (ij % 97) as u16
                    } else {
                        1000 + (ij % 89) as u16
                    }
                })
                .collect();
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w as u32, w as u32, px)
                .unwrap()
                .save(dir.join(format!("slice_{k:04}.png")))
                .unwrap();
        }
        std::fs::write(
            dir.join("volume.json"),
            r#"{"voxel_size_m": 3.578e-5, "tissue_threshold": 10000, "landmark_threshold": 40000}"#,
        )
        .unwrap();
    }
    let mut t_read = Vec::new();
    for r in 0..runs {
        let t = Instant::now();
        let v = slices::read(&dir, None).unwrap();
        let s = t.elapsed().as_secs_f64();
        println!(
            "slice stack {n} × {w}² 16-bit PNG: run {r}: {s:.3} s ({:?} labels {:?})",
            v.dims,
            v.label_counts()
        );
        t_read.push(s);
    }
    println!(
        "slice stack read: median {:.3} s over {runs} runs",
        median(t_read)
    );

    let stl = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/bat-head-sonotracelab.stl");
    if stl.exists() {
        let mut t_vox = Vec::new();
        for r in 0..runs {
            let t = Instant::now();
            let mesh = triangles::read_mesh(&stl, 1e-3).unwrap();
            let v = voxelize::voxelize(&mesh, 1e-4).unwrap();
            let s = t.elapsed().as_secs_f64();
            println!(
                "bat head STL at 0.1 mm: run {r}: {s:.3} s, {:?} voxels, {:.1} mm³",
                v.dims,
                v.label_counts()[1] as f64 * 1e-3
            );
            t_vox.push(s);
        }
        println!(
            "bat head voxelise: median {:.3} s over {runs} runs",
            median(t_vox)
        );
    } else {
        println!(
            "skipping the bat head: the STL {} is absent (read in place from ../shared/data beside the workspace, whose README forbids copies in the repository)",
            stl.display()
        );
    }
}
