//! Slice stacks: a folder of 2-D images (PNG, TIFF, BMP; 8- or 16-bit grayscale), one
//! per z slice, as micro-CT reconstruction software exports them, plus a JSON sidecar
//! `volume.json` in the same folder:
//!
//! ```json
//! { "voxel_size_m": 3.578e-5, "origin_m": [0, 0, 0],
//!   "tissue_threshold": 60, "landmark_threshold": 200 }
//! ```
//!
//! or `"labels": true` (and no thresholds) when the pixels already are labels 0/1/2.
//! Slices are ordered by file name with digit runs compared as numbers
//! (`s2.png` < `s10.png`); image column = x, row = y, slice = z. All slices must have
//! the same size and bit depth. Colour images are refused (convert to gray first).

use crate::error::{DeformError, Result};
use crate::volume::{GrayThresholds, Volume};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The sidecar's fields.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    /// Voxel edge, metres.
    pub voxel_size_m: f64,
    /// Corner of voxel (0, 0, 0), metres.
    #[serde(default)]
    pub origin_m: [f64; 3],
    /// Lowest gray value of tissue.
    #[serde(default)]
    pub tissue_threshold: Option<f64>,
    /// Lowest gray value of landmark contrast agent.
    #[serde(default)]
    pub landmark_threshold: Option<f64>,
    /// The pixels are labels (0 air, 1 tissue, 2 landmark).
    #[serde(default)]
    pub labels: bool,
}

/// Name of the sidecar file.
pub const SIDECAR: &str = "volume.json";

fn natural_key(name: &str) -> Vec<(u8, u128, String)> {
    let mut out = Vec::new();
    let mut chars = name.chars().peekable();
    while let Some(&c) = chars.peek() {
        let mut run = String::new();
        let digits = c.is_ascii_digit();
        while let Some(&d) = chars.peek() {
            if d.is_ascii_digit() != digits {
                break;
            }
            run.push(d);
            chars.next();
        }
        if digits {
            out.push((0, run.parse().unwrap_or(u128::MAX), run));
        } else {
            out.push((1, 0, run));
        }
    }
    out
}

/// The slice files of a folder in slice order.
pub fn slice_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DeformError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let ext = p
                .extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            matches!(ext.as_str(), "png" | "tif" | "tiff" | "bmp")
        })
        .collect();
    files.sort_by_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
    Ok(files)
}

enum Slice {
    Gray8(Vec<u8>),
    Gray16(Vec<u16>),
}

fn decode(path: &Path) -> Result<(u32, u32, Slice)> {
    let img = image::open(path)
        .map_err(|e| DeformError::library(path, "image", "not a readable image", e))?;
    let (w, h) = (img.width(), img.height());
    match img {
        image::DynamicImage::ImageLuma8(b) => Ok((w, h, Slice::Gray8(b.into_raw()))),
        image::DynamicImage::ImageLuma16(b) => Ok((w, h, Slice::Gray16(b.into_raw()))),
        other => Err(DeformError::bad_file(
            path,
            "pixel format",
            format!("expected 8- or 16-bit grayscale, got {:?}", other.color()),
        )),
    }
}

/// Reads a slice folder. `thresholds` overrides the sidecar's.
pub fn read(dir: &Path, thresholds: Option<GrayThresholds>) -> Result<Volume> {
    let sidecar_path = dir.join(SIDECAR);
    let text = crate::limits::read_text(&sidecar_path).map_err(|e| {
        DeformError::bad_file(
            &sidecar_path,
            "sidecar",
            format!("{e} (a slice folder needs {SIDECAR} with voxel_size_m and thresholds)"),
        )
    })?;
    let sidecar: Sidecar = serde_json::from_str(&text).map_err(|e| {
        DeformError::library(
            &sidecar_path,
            "sidecar",
            "expected voxel_size_m, origin_m, tissue_threshold, landmark_threshold or labels",
            e,
        )
    })?;
    crate::limits::check_voxel_size(&sidecar_path, "voxel_size_m", sidecar.voxel_size_m)?;
    let thresholds = match (
        thresholds,
        sidecar.tissue_threshold,
        sidecar.landmark_threshold,
        sidecar.labels,
    ) {
        (Some(t), _, _, _) => Some(t),
        (None, Some(t), Some(l), false) => Some(GrayThresholds {
            tissue_min: t,
            landmark_min: l,
        }),
        (None, None, None, true) => None,
        _ => {
            return Err(DeformError::bad_file(
                &sidecar_path,
                "tissue_threshold, landmark_threshold",
                "give both thresholds for gray images, or \"labels\": true for label images",
            ))
        }
    };
    let files = slice_files(dir)?;
    if files.is_empty() {
        return Err(DeformError::bad_file(
            dir,
            "slices",
            "no .png/.tif/.tiff/.bmp files in the folder",
        ));
    }
    // The whole stack (up to 16-bit values, plus one label byte per voxel) must fit in
    // the memory budget before any slice is decoded; the first slice's header says its size.
    let (w0, h0) = image::ImageReader::open(&files[0])
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| DeformError::io(&files[0], e))?
        .into_dimensions()
        .map_err(|e| DeformError::library(&files[0], "image", "no readable image header", e))?;
    crate::limits::MemoryBudget::default().check(
        dir,
        "slices",
        &format!("{} slices of {w0} × {h0} px", files.len()),
        crate::limits::product(&[w0 as usize, h0 as usize, files.len()]),
        3,
    )?;
    let decoded: Vec<(u32, u32, Slice)> =
        files.par_iter().map(|f| decode(f)).collect::<Result<_>>()?;
    let (w, h) = (decoded[0].0, decoded[0].1);
    for (f, (wi, hi, _)) in files.iter().zip(&decoded) {
        if (*wi, *hi) != (w, h) {
            return Err(DeformError::bad_file(
                f,
                "size",
                format!(
                    "{wi} × {hi} px, but {} is {w} × {h} px: all slices must have one size",
                    files[0].display()
                ),
            ));
        }
    }
    let mut labels = Vec::with_capacity(w as usize * h as usize * files.len());
    for (f, (_, _, s)) in files.iter().zip(&decoded) {
        let l = match s {
            Slice::Gray8(v) => super::labels_from_values(f, "pixels", v, thresholds)?,
            Slice::Gray16(v) => super::labels_from_values(f, "pixels", v, thresholds)?,
        };
        labels.extend(l);
    }
    let mut volume = Volume::new(
        [w as usize, h as usize, files.len()],
        sidecar.voxel_size_m,
        sidecar.origin_m,
    )?;
    volume.labels = labels;
    volume.validate(&dir.display().to_string())?;
    Ok(volume)
}

/// Writes a slice folder of 8-bit label PNGs plus the sidecar (`"labels": true`):
/// the inverse of [`read`], for tests and for exporting to image tools.
pub fn write_labels(dir: &Path, volume: &Volume) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| DeformError::io(dir, e))?;
    let [nx, ny, nz] = volume.dims;
    (0..nz).into_par_iter().try_for_each(|k| {
        let slab = volume.labels[k * nx * ny..(k + 1) * nx * ny].to_vec();
        let img = image::GrayImage::from_raw(nx as u32, ny as u32, slab).expect("slab size");
        let p = dir.join(format!("slice_{k:05}.png"));
        img.save(&p)
            .map_err(|e| DeformError::library(&p, "write", "the PNG encoder failed", e))
    })?;
    let sidecar = Sidecar {
        voxel_size_m: volume.voxel_size_m,
        origin_m: volume.origin_m,
        tissue_threshold: None,
        landmark_threshold: None,
        labels: true,
    };
    let p = dir.join(SIDECAR);
    std::fs::write(&p, serde_json::to_string_pretty(&sidecar).expect("sidecar"))
        .map_err(|e| DeformError::io(&p, e))
}

#[cfg(test)]
mod tests {
    use super::natural_key;

    #[test]
    fn natural_order_compares_digit_runs_as_numbers() {
        let mut names = vec!["s10.png", "s2.png", "s1.png"];
        names.sort_by_key(|n| natural_key(n));
        assert_eq!(names, vec!["s1.png", "s2.png", "s10.png"]);
    }
}
