//! Writes a small closed hex shell (radius, thickness in metres) as HDF5 `/nodes`
//! (n×3 f64) and `/elements` (m×8 u64, VTK order), for `pinna beampattern` smoke runs.
//! `cargo run --release -p acoustics --example shell_mesh -- OUT.h5 [radius] [thickness]`
use std::f64::consts::PI;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let r: f64 = a.get(1).map(|s| s.parse().unwrap()).unwrap_or(3e-3);
    let t: f64 = a.get(2).map(|s| s.parse().unwrap()).unwrap_or(0.3e-3);
    let (nt, np) = (16, 32);
    let mut nodes = Vec::new();
    for layer in 0..2 {
        let rr = r + t * layer as f64;
        for i in 0..=nt {
            let th = PI * i as f64 / nt as f64;
            for j in 0..np {
                let ph = 2.0 * PI * j as f64 / np as f64;
                nodes.extend([
                    rr * th.sin() * ph.cos(),
                    rr * th.sin() * ph.sin(),
                    rr * th.cos(),
                ]);
            }
        }
    }
    let id = |l: usize, i: usize, j: usize| (l * (nt + 1) * np + i * np + (j % np)) as u64;
    let mut els = Vec::new();
    for i in 0..nt {
        for j in 0..np {
            els.extend([
                id(0, i, j),
                id(0, i + 1, j),
                id(0, i + 1, j + 1),
                id(0, i, j + 1),
                id(1, i, j),
                id(1, i + 1, j),
                id(1, i + 1, j + 1),
                id(1, i, j + 1),
            ]);
        }
    }
    let f = hdf5::File::create(&a[0]).unwrap();
    f.new_dataset::<f64>()
        .shape([nodes.len() / 3, 3])
        .create("nodes")
        .unwrap()
        .write_raw(&nodes)
        .unwrap();
    f.new_dataset::<u64>()
        .shape([els.len() / 8, 8])
        .create("elements")
        .unwrap()
        .write_raw(&els)
        .unwrap();
    println!(
        "wrote {} nodes, {} elements to {}",
        nodes.len() / 3,
        els.len() / 8,
        a[0]
    );
}
