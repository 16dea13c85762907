//! DICOM CT series: a folder of single-frame `.dcm` files (one slice each), as a
//! scanner or reconstruction software exports them, read with `dicom-object`
//! (dicom-rs).
//!
//! The concepts, one module each: one file's header (`header`), one slice's pixel
//! data as HU (`pixels`) and the geometry of a series from its headers (`scan`);
//! here the series, the sidecar and the labelled volume.
//!
//! **As a [`Volume`]** ([`read`]): pinna's volumes are axis-aligned with cubic voxels,
//! so the orientation must be axis-aligned (each of **r**, **c**, **n** within
//! [`ORIENTATION_TOL`] of ±x, ±y or ±z; the grid is permuted and flipped so that
//! i, j, k run along +x, +y, +z of the patient frame) and the three spacings equal
//! within [`SPACING_REL_TOL`]. The origin is the patient-frame corner of voxel
//! (0, 0, 0). Labels come from HU thresholds (`tissue_min ≤ HU < landmark_min` →
//! tissue), given by the caller or by `volume.json` in the folder:
//!
//! ```json
//! { "tissue_threshold_hu": -300, "landmark_threshold_hu": 1500 }
//! ```
//!
//! Sizes read from the headers (rows × columns × slices) are checked against the
//! [`MemoryBudget`] before the pixel data is read.

// Index loops mirror the formulas (axes q, patient axes a).
#![allow(clippy::needless_range_loop)]

mod header;
mod pixels;
mod scan;

use crate::error::{DeformError, Result};
use crate::limits::{product, MemoryBudget};
use crate::volume::{GrayThresholds, Volume};
use pixels::read_slice;
use rayon::prelude::*;
use scan::scan;
use std::path::{Path, PathBuf};

read_with_default_budget!(
    "Reads a DICOM series as a labelled [`Volume`] (default memory budget); `thresholds` \
     (HU) override those of `volume.json`."
);

/// Relative tolerance on slice gaps (each against their mean) and on the equality of
/// the three spacings: 0.1 %. DS values carry ≥ 6 significant digits, so rounding is
/// far below it; a missing slice (a gap of 2×) or a 5 % mismatch is far above.
pub const SPACING_REL_TOL: f64 = 1e-3;

/// Largest deviation of a direction cosine from a unit axis (and of **r**·**c** from 0)
/// accepted as axis-aligned (orthogonal).
pub const ORIENTATION_TOL: f64 = 1e-4;

/// Explicit VR Big Endian (retired from the standard, still found in old archives).
const EXPLICIT_VR_BIG_ENDIAN: &str = "1.2.840.10008.1.2.2";

/// Name of the thresholds sidecar in a DICOM folder.
pub const SIDECAR: &str = "volume.json";

/// HU thresholds stored beside a DICOM series.
#[derive(Clone, Copy, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    /// Lowest HU counted as tissue.
    pub tissue_threshold_hu: f64,
    /// Lowest HU counted as landmark contrast agent.
    pub landmark_threshold_hu: f64,
}

/// A DICOM series in its own grid (no permutation, no thresholds).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Columns, rows, slices: the extents along i (**r**), j (**c**), k (**n**).
    pub dims: [usize; 3],
    /// Spacing along i, j, k, metres.
    pub spacing_m: [f64; 3],
    /// Patient-frame position of the centre of voxel (0, 0, 0), metres.
    pub first_centre_m: [f64; 3],
    /// Unit vectors **r**, **c**, **n** of increasing i, j, k.
    pub axes: [[f64; 3]; 3],
    /// Hounsfield units, i fastest, then j, then k (slices in increasing sₖ).
    pub hu: Vec<f32>,
    /// The slice files in slice order.
    pub files: Vec<PathBuf>,
    /// SeriesInstanceUID (empty when absent).
    pub series_uid: String,
}

/// What one file's header says (no pixel data).
#[derive(Clone, Debug)]
struct Header {
    path: PathBuf,
    series_uid: String,
    rows: usize,
    cols: usize,
    /// (row spacing, column spacing), mm.
    pixel_spacing_mm: [f64; 2],
    ipp_mm: [f64; 3],
    iop: [f64; 6],
    slope: f64,
    intercept: f64,
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
    /// SpacingBetweenSlices or SliceThickness, mm (used for a single slice only).
    thickness_mm: Option<f64>,
    big_endian: bool,
}

/// True when `dir` is a folder holding DICOM files (a `.dcm`/`.dicom` name, or a
/// file with the `DICM` magic at byte 128), rather than a slice stack of images.
pub fn is_dicom_folder(dir: &Path) -> bool {
    dir.is_dir() && dicom_files(dir).map(|f| !f.is_empty()).unwrap_or(false)
}

/// True when `path` is a DICOM folder or a single DICOM file.
pub fn is_dicom(path: &Path) -> bool {
    if path.is_dir() {
        return is_dicom_folder(path);
    }
    has_dicom_name(path) || has_magic(path)
}

fn has_dicom_name(p: &Path) -> bool {
    let ext = p
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    matches!(ext.as_str(), "dcm" | "dicom")
}

fn has_magic(p: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 132];
    std::fs::File::open(p)
        .and_then(|mut f| f.read_exact(&mut head))
        .map(|_| &head[128..132] == b"DICM")
        .unwrap_or(false)
}

/// The DICOM files of a folder (by name, or extension-less with the `DICM` magic), in
/// name order; `DICOMDIR` index files and the sidecar are left out.
pub fn dicom_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DeformError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| {
            let name = p.file_name().unwrap_or_default().to_string_lossy();
            if name.eq_ignore_ascii_case("DICOMDIR") || name.starts_with('.') {
                return false;
            }
            has_dicom_name(p) || (p.extension().is_none() && has_magic(p))
        })
        .collect();
    files.sort();
    Ok(files)
}

fn bad(path: &Path, field: &str, problem: impl Into<String>) -> DeformError {
    DeformError::bad_file(path, field, problem)
}

fn unreadable(path: &Path, e: impl std::fmt::Display) -> DeformError {
    bad(
        path,
        "DICOM",
        format!("not a readable DICOM file ({e}); a truncated or partly copied file?"),
    )
}

/// Field names with their tags, as messages print them.
const F_SPACING: &str = "PixelSpacing (0028,0030)";
const F_IPP: &str = "ImagePositionPatient (0020,0032)";
const F_IOP: &str = "ImageOrientationPatient (0020,0037)";

/// The geometry of a series, from the headers alone.
struct Geometry {
    headers: Vec<Header>,
    dims: [usize; 3],
    spacing_m: [f64; 3],
    first_centre_m: [f64; 3],
    axes: [[f64; 3]; 3],
}

/// Reads a DICOM series (a folder, or one file) in its own grid, HU as stored. The
/// headers' sizes (4 bytes per voxel) are checked against `budget` before any pixel
/// data is read.
pub fn read_series(path: &Path, budget: MemoryBudget) -> Result<Series> {
    let g = scan(path)?;
    budget.check(
        path,
        "Rows, Columns, slices",
        &format!(
            "{} slices of {} × {} px (4-byte HU values)",
            g.dims[2], g.dims[0], g.dims[1]
        ),
        product(&g.dims),
        4,
    )?;
    let slices: Vec<Vec<f32>> = g
        .headers
        .par_iter()
        .map(|h| read_slice(h, budget))
        .collect::<Result<_>>()?;
    Ok(Series {
        dims: g.dims,
        spacing_m: g.spacing_m,
        first_centre_m: g.first_centre_m,
        axes: g.axes,
        hu: slices.concat(),
        files: g.headers.iter().map(|h| h.path.clone()).collect(),
        series_uid: g.headers[0].series_uid.clone(),
    })
}

/// The HU thresholds of `volume.json` in the series folder (or beside a single file),
/// if the file exists.
pub fn read_sidecar(path: &Path) -> Result<Option<GrayThresholds>> {
    let dir = if path.is_dir() {
        path
    } else {
        path.parent().unwrap_or(Path::new("."))
    };
    let p = dir.join(SIDECAR);
    if !p.exists() {
        return Ok(None);
    }
    let text = crate::limits::read_text(&p)?;
    let s: Sidecar = serde_json::from_str(&text).map_err(|e| {
        DeformError::library(
            &p,
            "sidecar",
            format!(
                "a DICOM folder's {SIDECAR} holds tissue_threshold_hu and landmark_threshold_hu"
            ),
            e,
        )
    })?;
    Ok(Some(GrayThresholds {
        tissue_min: s.tissue_threshold_hu,
        landmark_min: s.landmark_threshold_hu,
    }))
}

/// [`read`] with an explicit memory budget (two label bytes per voxel and one HU slice
/// per thread must fit).
pub fn read_with_budget(
    path: &Path,
    thresholds: Option<GrayThresholds>,
    budget: MemoryBudget,
) -> Result<Volume> {
    let g = scan(path)?;
    let t = match thresholds {
        Some(t) => t,
        None => read_sidecar(path)?.ok_or_else(|| {
            bad(
                path,
                "thresholds",
                format!(
                    "a DICOM series needs HU thresholds: write {SIDECAR} in the folder with \
                     {{\"tissue_threshold_hu\": …, \"landmark_threshold_hu\": …}} \
                     (`pinna inspect` prints the series' HU range)"
                ),
            )
        })?,
    };
    t.check(&format!("{} (thresholds in HU)", path.display()))?;
    // Isotropic voxels.
    let h = g.spacing_m[0];
    if g.spacing_m
        .iter()
        .any(|s| (s - h).abs() > SPACING_REL_TOL * h)
    {
        let mm = g.spacing_m.map(|v| v * 1e3);
        return Err(bad(
            path,
            "PixelSpacing (0028,0030), slice spacing",
            format!(
                "voxels of {:.6} × {:.6} × {:.6} mm (columns, rows, slices); pinna's volumes \
                 need cubic voxels (equal within {} %): resample the series to isotropic voxels",
                mm[0],
                mm[1],
                mm[2],
                SPACING_REL_TOL * 100.0
            ),
        ));
    }
    // Axis-aligned: input axis q runs along output axis axis[q] with sign sign[q].
    let mut axis = [0usize; 3];
    let mut sign = [1.0f64; 3];
    for q in 0..3 {
        let d = g.axes[q];
        let a = (0..3)
            .max_by(|&x, &y| d[x].abs().total_cmp(&d[y].abs()))
            .unwrap_or(0);
        if (d[a].abs() - 1.0).abs() > ORIENTATION_TOL
            || (0..3).any(|b| b != a && d[b].abs() > ORIENTATION_TOL)
        {
            return Err(bad(
                &g.headers[0].path,
                F_IOP,
                format!(
                    "{:?} is oblique (axis {} = {d:?}); pinna's volumes are axis-aligned: \
                     expected each direction cosine within {ORIENTATION_TOL} of ±x, ±y, ±z \
                     (resample the series onto the patient axes)",
                    g.headers[0].iop,
                    ["row (i)", "column (j)", "normal (k)"][q]
                ),
            ));
        }
        axis[q] = a;
        sign[q] = d[a].signum();
    }
    let n_vox = product(&g.dims);
    budget.check(
        path,
        "Rows, Columns, slices",
        &format!(
            "{} slices of {} × {} px (2 label bytes per voxel)",
            g.dims[2], g.dims[0], g.dims[1]
        ),
        n_vox,
        2,
    )?;
    let slices: Vec<Vec<u8>> = g
        .headers
        .par_iter()
        .map(|hd| {
            let hu = read_slice(hd, budget)?;
            Ok(hu.iter().map(|&v| t.label(v as f64)).collect())
        })
        .collect::<Result<_>>()?;
    let mut dims = [0usize; 3];
    for q in 0..3 {
        dims[axis[q]] = g.dims[q];
    }
    let mut origin = [0.0f64; 3];
    for q in 0..3 {
        let a = axis[q];
        let far = if sign[q] > 0.0 {
            0.0
        } else {
            (g.dims[q] - 1) as f64 * h
        };
        origin[a] = g.first_centre_m[a] - far - 0.5 * h;
    }
    let mut volume = Volume::new(dims, h, origin)?;
    let [ni, nj, _] = g.dims;
    let stride = [1, dims[0], dims[0] * dims[1]];
    // Output index of input (i, j, k): Σ_q stride[axis q] · (q or N_q − 1 − q).
    let place = |q: usize, v: usize| -> usize {
        let o = if sign[q] > 0.0 { v } else { g.dims[q] - 1 - v };
        o * stride[axis[q]]
    };
    for (k, slab) in slices.iter().enumerate() {
        let ok = place(2, k);
        for j in 0..nj {
            let oj = ok + place(1, j);
            for i in 0..ni {
                volume.labels[oj + place(0, i)] = slab[i + ni * j];
            }
        }
    }
    volume.validate(&path.display().to_string())?;
    Ok(volume)
}
