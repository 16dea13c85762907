//! Cost of the deterministic landmark-space build (issue 19): the default parameters
//! (sequential Cholesky, column blocks of the 3l-column solve over the pool) against
//! faer's parallel kernels (`Par::rayon(t)`, whose bits depend on t), on the half
//! cylindrical shell of `benches/elastic_fit.rs` scaled by SCALE (1 ≈ 1 M dofs) with 60
//! landmarks. Prints factor and solve seconds of each, the median of RUNS.
//!
//! `RAYON_NUM_THREADS=2 cargo run --release -p deform --example landmark_space_par -- 0.5 3`

use deform::elasticity::{assemble_stiffness, Material};
use deform::fit::{LandmarkSpace, LandmarkSpaceParams};
use deform::landmark_selection::LandmarkSelection;
use deform::mesh::HexMesh;
use deform::volume::{Volume, TISSUE};
use faer::Par;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scale: f64 = args.get(1).map_or(0.5, |s| s.parse().expect("SCALE"));
    let runs: usize = args.get(2).map_or(3, |s| s.parse().expect("RUNS"));
    let r = (200.0 * scale).round();
    let hgt = (200.0 * scale).round() as usize;
    let (nx, ny) = ((2.0 * r + 12.0) as usize, (r + 12.0) as usize);
    let mut v = Volume::new([nx, ny, hgt], 1e-4, [0.0; 3]).unwrap();
    for k in 0..hgt {
        for j in 0..ny {
            for i in 0..nx {
                let x = i as f64 + 0.5 - (r + 6.0);
                let y = j as f64 + 0.5;
                let rho = (x * x + y * y).sqrt();
                if rho >= r - 1.0 && rho < r + 1.0 && y >= 1.0 {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    let mesh = HexMesh::from_volume(&v).unwrap();
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    // 60 landmark elements spread over the shell.
    let ne = mesh.element_count();
    let elements: Vec<usize> = (0..60).map(|i| (i * 7919 * 13) % ne).collect();
    let sel = LandmarkSelection::from_elements(&mesh, &elements).unwrap();
    println!(
        "{} dofs, 60 landmarks, {} threads",
        k.n,
        rayon::current_num_threads()
    );
    let median = pinna_util::median;
    for (name, par) in [
        (
            "default (Par::Seq factor, column blocks over the pool)",
            Par::Seq,
        ),
        (
            "Par::rayon(0) (all threads, thread-count dependent)",
            Par::rayon(0),
        ),
    ] {
        let (mut f, mut s) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            let params = LandmarkSpaceParams {
                par,
                ..LandmarkSpaceParams::default()
            };
            let ls = LandmarkSpace::build(&mesh, &k, &sel, params).unwrap();
            f.push(ls.info().factor_s);
            s.push(ls.info().solve_s);
        }
        println!(
            "{name}: factor {:.2} s, solve + F {:.2} s (median of {runs})",
            median(f),
            median(s)
        );
    }
}
