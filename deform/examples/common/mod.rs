//! What several examples share (not an example itself: cargo runs only `examples/*.rs`).

use deform::volume::{Volume, TISSUE};

/// A voxel ball of radius `r_voxels` voxels of edge `h` metres, centred in its box with
/// two empty voxels on each side (the curvature benchmarks' test object).
pub fn voxel_ball(r_voxels: f64, h: f64) -> Volume {
    let n = (2.0 * r_voxels).ceil() as usize + 4;
    let mut v = Volume::new([n, n, n], h, [0.0; 3]).unwrap();
    let c = n as f64 * h / 2.0;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = v.voxel_centre([i, j, k]);
                let d = ((p[0] - c).powi(2) + (p[1] - c).powi(2) + (p[2] - c).powi(2)).sqrt();
                if d <= r_voxels * h {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    v
}
