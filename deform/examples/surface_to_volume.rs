//! Voxelises a closed surface (STL, PLY, OBJ; millimetres) into a labelled volume file
//! (NRRD `.nrrd`, or HDF5 otherwise): the same solid as a volume, e.g. to compare
//! `pinna beampattern --shape head.stl` with `--shape head.nrrd` (BENCHMARKS.md, issue 16).
//!
//! `cargo run --release -p deform --example surface_to_volume -- head.stl 0.1 head.nrrd`
use deform::volume_io::{hdf5_volume, nrrd, triangles, voxelize};
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: surface_to_volume SURFACE VOXEL_MM OUT(.nrrd|.h5)");
        std::process::exit(2);
    }
    let (surface, out) = (Path::new(&args[1]), Path::new(&args[3]));
    let h_mm: f64 = args[2].parse().expect("VOXEL_MM: a number of millimetres");
    let mesh = triangles::read_mesh(surface, 1e-3).unwrap_or_else(|e| fail(e));
    let volume = voxelize::voxelize(&mesh, h_mm * 1e-3).unwrap_or_else(|e| fail(e));
    let written = if out.extension().is_some_and(|e| e == "nrrd") {
        nrrd::write(out, &volume, true)
    } else {
        hdf5_volume::write(out, &volume)
    };
    written.unwrap_or_else(|e| fail(e));
    let solid = volume.label_counts()[1];
    println!(
        "{}: {:?} voxels of {h_mm} mm, {solid} solid ({:.1} mm³)",
        out.display(),
        volume.dims,
        solid as f64 * h_mm.powi(3)
    );
}

fn fail(e: impl std::fmt::Display) -> ! {
    eprintln!("error: {e}");
    std::process::exit(1);
}
