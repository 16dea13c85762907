//! Benchmark (issue 3): the landmark-space build on a real CT model (the phantom), with
//! its phases and peak memory, for a choice of fill-reducing ordering.
//!
//! ```text
//! cargo run --release -p deform --example bench_phantom_build -- CT.h5 [nd|amd|symbolic]
//! ```
//!
//! `symbolic` only prints the fill (stored values of L) of each ordering, without a
//! numeric factorisation. Landmarks: every dot of the CT (label 2), as `pinna cycle`
//! uses when every frame sees every dot.
use deform::elasticity::{assemble_stiffness, Material};
use deform::fit::ordering::nested_dissection_dofs;
use deform::fit::{landmark_space::Ordering, LandmarkSpace, LandmarkSpaceParams};
use deform::landmark_selection::LandmarkSelection;
use deform::landmarks::extract_landmarks;
use deform::mesh::HexMesh;
use std::time::Instant;

fn vm_hwm_gb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1e6)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ct = args
        .get(1)
        .expect("usage: bench_phantom_build CT.h5 [nd|amd|symbolic]");
    let mode = args.get(2).map_or("nd", String::as_str);
    let t = Instant::now();
    let volume = deform::volume_io::read_any(std::path::Path::new(ct), &Default::default())
        .expect("CT volume");
    let mesh = HexMesh::from_volume(&volume).expect("mesh");
    let dots = extract_landmarks(&volume).expect("landmarks");
    let elements: Vec<usize> = dots
        .iter()
        .map(|d| {
            mesh.element_voxel
                .binary_search(&d.voxel)
                .expect("dot voxel in mesh")
        })
        .collect();
    let selection = LandmarkSelection::from_elements(&mesh, &elements).expect("selection");
    println!(
        "model: {} nodes, {} dofs, {} elements, {} landmarks; read + mesh {:.1} s",
        mesh.node_count(),
        3 * mesh.node_count(),
        mesh.element_count(),
        selection.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let k = assemble_stiffness(&mesh, Material::default()).expect("stiffness");
    println!(
        "stiffness: {:.2} s, {} stored entries",
        t.elapsed().as_secs_f64(),
        k.val.len()
    );
    if mode == "symbolic" {
        for (name, order) in [
            ("nested dissection", Some(nested_dissection_dofs(&mesh))),
            ("AMD", None),
        ] {
            let t = Instant::now();
            let len =
                deform::fit::cholesky::symbolic_factor_len(&k, order.as_deref()).expect("symbolic");
            println!(
                "{name}: L has {len} values ({:.2} GB), symbolic {:.1} s",
                len as f64 * 8e-9,
                t.elapsed().as_secs_f64()
            );
        }
        return;
    }
    let params = LandmarkSpaceParams {
        ordering: if mode == "amd" {
            Ordering::Amd
        } else {
            Ordering::NestedDissection
        },
        ..Default::default()
    };
    let t = Instant::now();
    let ls = LandmarkSpace::build(&mesh, &k, &selection, params).expect("build");
    let info = ls.info();
    println!(
        "landmark-space build ({mode}): {:.1} s = factor {:.1} s + {}-column solve and F {:.1} s; L {} values ({:.2} GB); VmHWM {:.2} GB",
        t.elapsed().as_secs_f64(),
        info.factor_s,
        3 * info.landmarks,
        info.solve_s,
        info.factor_len,
        info.factor_len as f64 * 8e-9,
        vm_hwm_gb()
    );
}
