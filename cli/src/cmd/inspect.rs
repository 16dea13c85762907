//! `pinna inspect`: say what a volume, mesh or result file holds.

use anyhow::{Context, Result};
use deform::volume_io::{self, ReadOptions};
use std::path::{Path, PathBuf};

/// Print what a file holds: CT volumes (HDF5, NRRD, slice folders, DICOM series — with
/// their HU range, to choose thresholds —, STL/PLY surfaces),
/// hex meshes (HDF5 `/nodes` + `/elements`), phantom ground truth, SOFA beampatterns,
/// or any other HDF5 file's datasets.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna inspect phantom/ct.h5\n  pinna inspect scans/slices/ --json\n  pinna inspect scans/dicom-series/\n  pinna inspect head.stl --voxel-mm 0.2"
)]
pub struct Args {
    /// File or slice folder to describe.
    pub file: PathBuf,
    /// Voxel edge for surface meshes (STL/PLY), millimetres.
    #[arg(long)]
    pub voxel_mm: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn describe_volume(path: &Path, v: &deform::Volume, json: bool) -> Result<()> {
    let c = v.label_counts();
    let h = v.voxel_size_m;
    if json {
        println!(
            "{}",
            serde_json::json!({"kind": "volume", "path": path, "dims": v.dims, "voxel_size_m": h,
                "origin_m": v.origin_m, "air_voxels": c[0], "tissue_voxels": c[1], "landmark_voxels": c[2],
                "solid_volume_m3": (c[1] + c[2]) as f64 * h.powi(3)})
        );
    } else {
        println!("{}: CT volume", path.display());
        println!(
            "  dims        {} × {} × {} voxels (x, y, z)",
            v.dims[0], v.dims[1], v.dims[2]
        );
        println!("  voxel       {:.4} mm, origin {:?} m", h * 1e3, v.origin_m);
        println!(
            "  labels      air {}, tissue {}, landmark {}",
            c[0], c[1], c[2]
        );
        println!(
            "  solid       {:.2} mm³",
            (c[1] + c[2]) as f64 * h.powi(3) * 1e9
        );
    }
    Ok(())
}

/// A DICOM series: its grid, spacing, orientation and HU range; the labelled volume too
/// when its folder has HU thresholds (volume.json).
fn describe_dicom(path: &Path, json: bool) -> Result<()> {
    use deform::volume_io::dicom;
    let s = dicom::read_series(path, deform::limits::MemoryBudget::default())?;
    let lo = s.hu.iter().cloned().fold(f32::INFINITY, f32::min);
    let hi = s.hu.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let thresholds = dicom::read_sidecar(path)?;
    // A series that is not a pinna volume (anisotropic, oblique) is still described.
    let volume = thresholds.map(|t| dicom::read(path, Some(t)).map_err(|e| e.to_string()));
    if json {
        let mut v = serde_json::json!({"kind": "dicom series", "path": path, "dims": s.dims,
            "spacing_m": s.spacing_m, "first_centre_m": s.first_centre_m, "axes": s.axes,
            "hu_min": lo, "hu_max": hi, "series_uid": s.series_uid, "files": s.files.len()});
        if let Some(Err(e)) = &volume {
            v["volume_error"] = serde_json::json!(e);
        }
        if let Some(Ok(vol)) = &volume {
            let c = vol.label_counts();
            v["volume"] = serde_json::json!({"dims": vol.dims, "voxel_size_m": vol.voxel_size_m,
                "origin_m": vol.origin_m, "air_voxels": c[0], "tissue_voxels": c[1], "landmark_voxels": c[2]});
        }
        println!("{v}");
        return Ok(());
    }
    println!("{}: DICOM series {}", path.display(), s.series_uid);
    println!(
        "  dims        {} × {} × {} voxels (columns, rows, slices), {} files",
        s.dims[0],
        s.dims[1],
        s.dims[2],
        s.files.len()
    );
    println!(
        "  spacing     {:.6} × {:.6} × {:.6} mm",
        s.spacing_m[0] * 1e3,
        s.spacing_m[1] * 1e3,
        s.spacing_m[2] * 1e3
    );
    println!(
        "  axes        row {:?}, column {:?}, normal {:?} (patient frame)",
        s.axes[0], s.axes[1], s.axes[2]
    );
    println!("  HU          {lo} – {hi}");
    match &volume {
        Some(Err(e)) => println!("  labels      not a pinna volume: {e}"),
        Some(Ok(v)) => {
            let c = v.label_counts();
            println!(
                "  labels      air {}, tissue {}, landmark {} (thresholds of {})",
                c[0],
                c[1],
                c[2],
                dicom::SIDECAR
            );
        }
        None => println!(
            "  labels      none yet: write {} with tissue_threshold_hu and landmark_threshold_hu",
            dicom::SIDECAR
        ),
    }
    Ok(())
}

fn describe_hdf5(path: &Path, json: bool) -> Result<()> {
    let file = deform::hdf5_file::open(path)
        .with_context(|| format!("{}: not a readable HDF5 file", path.display()))?;
    let names = file.member_names().unwrap_or_default();
    if names.iter().any(|n| n == "volume") {
        let v = volume_io::hdf5_volume::read(path, None)?;
        return describe_volume(path, &v, json);
    }
    let kind = if names.iter().any(|n| n == "nodes_m") {
        "phantom ground truth"
    } else if names.iter().any(|n| n == "nodes") && names.iter().any(|n| n == "elements") {
        "hex mesh"
    } else if file
        .attr_names()
        .unwrap_or_default()
        .iter()
        .any(|a| a == "SOFAConventions")
    {
        "SOFA file"
    } else {
        "HDF5 file"
    };
    let mut datasets = Vec::new();
    for n in &names {
        if let Ok(ds) = file.dataset(n) {
            datasets.push((n.clone(), ds.shape()));
        }
    }
    if json {
        let list: Vec<_> = datasets
            .iter()
            .map(|(n, s)| serde_json::json!({"name": n, "shape": s}))
            .collect();
        println!(
            "{}",
            serde_json::json!({"kind": kind, "path": path, "datasets": list})
        );
    } else {
        println!("{}: {kind}", path.display());
        for (n, s) in &datasets {
            println!("  /{n:<24} {s:?}");
        }
    }
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    let path = &args.file;
    if let Err(e) = std::fs::metadata(path) {
        if e.kind() == std::io::ErrorKind::NotFound {
            anyhow::bail!("{}: no such file or folder", path.display());
        }
        anyhow::bail!("{}: cannot open: {e}", path.display());
    }
    if volume_io::dicom::is_dicom(path) {
        return describe_dicom(path, args.json);
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "h5" | "hdf5" | "hdf" | "sofa" => describe_hdf5(path, args.json),
        "vtk" => {
            use std::io::Read as _;
            deform::limits::regular_file_len(path)?;
            let mut head = Vec::new();
            std::fs::File::open(path)
                .and_then(|f| f.take(512).read_to_end(&mut head))
                .with_context(|| format!("reading {}", path.display()))?;
            let text = String::from_utf8_lossy(&head[..head.len().min(512)]).into_owned();
            let lines: Vec<&str> = text.lines().take(5).collect();
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({"kind": "vtk", "path": path, "header": lines})
                );
            } else {
                println!("{}: legacy VTK\n  {}", path.display(), lines.join("\n  "));
            }
            Ok(())
        }
        _ => {
            if let Some(v) = args.voxel_mm {
                if !(v.is_finite() && (0.001..=10.0).contains(&v)) {
                    let hint = deform::limits::unit_slip(v, 0.001..=10.0, "mm")
                        .map(|h| format!(": {v} mm: {h}"))
                        .unwrap_or_default();
                    anyhow::bail!("--voxel-mm {v}: expected a voxel edge in [0.001, 10] mm{hint}");
                }
            }
            let options = ReadOptions {
                voxel_size_m: args.voxel_mm.map(|v| v * 1e-3),
                ..Default::default()
            };
            let v = volume_io::read_any(path, &options)?;
            describe_volume(path, &v, args.json)
        }
    }
}
