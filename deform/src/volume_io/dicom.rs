//! DICOM CT series: a folder of single-frame `.dcm` files (one slice each), as a
//! scanner or reconstruction software exports them, read with `dicom-object`
//! (dicom-rs).
//!
//! **Values.** Hounsfield units from the stored values by the modality rescale,
//!
//! ```text
//! HU = RescaleSlope (0028,1053) · stored + RescaleIntercept (0028,1052)
//! ```
//!
//! (slope 1 and intercept 0 when absent, as pydicom's `apply_modality_lut`); stored
//! values are 8- or 16-bit, unsigned or two's complement (PixelRepresentation),
//! uncompressed (implicit/explicit VR little endian, explicit big endian). Compressed
//! (encapsulated) pixel data is refused with the transfer syntax named.
//!
//! **Geometry** (DICOM's patient frame, LPS, millimetres in the file, metres here).
//! ImageOrientationPatient (0020,0037) gives the unit vectors **r** (along a row:
//! increasing column index i) and **c** (down a column: increasing row index j); the
//! slice normal is **n** = **r** × **c**. PixelSpacing (0028,0030) is (row spacing,
//! column spacing) = (spacing along **c**, spacing along **r**). Slices are ordered by
//! sₖ = ImagePositionPatient (0020,0032) · **n**, increasing; the slice spacing is the
//! mean gap, and every gap must equal it within [`SPACING_REL_TOL`] (a missing or
//! duplicated slice, or a series of mixed spacing, is refused with the gap named).
//! A series is one SeriesInstanceUID; a folder holding several is refused.
//! ImagePositionPatient is the centre of the first voxel of its slice.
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

use crate::error::{DeformError, Result};
use crate::limits::{check_voxel_size, product, MemoryBudget};
use crate::volume::{GrayThresholds, Volume};
use dicom_core::value::{DicomValueType, PrimitiveValue, Value};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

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

fn floats(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<Vec<f64>> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_multi_float64().ok())
}

fn float(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<f64> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_float64().ok())
}

fn int(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<i64> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_int::<i64>().ok())
}

fn header_of(path: &Path, obj: &DefaultDicomObject) -> Result<Header> {
    let ts = obj.meta().transfer_syntax().to_string();
    let native = [
        uids::IMPLICIT_VR_LITTLE_ENDIAN,
        uids::EXPLICIT_VR_LITTLE_ENDIAN,
        EXPLICIT_VR_BIG_ENDIAN,
    ];
    if !native.contains(&ts.as_str()) {
        return Err(bad(
            path,
            "TransferSyntaxUID (0002,0010)",
            format!(
                "{ts} is a compressed or deflated encoding; expected uncompressed pixel data \
                 (implicit/explicit VR little endian): decompress first, e.g. `gdcmconv --raw`"
            ),
        ));
    }
    let need_int = |tag, name: &str| -> Result<i64> {
        int(obj, tag).ok_or_else(|| bad(path, name, "missing or not an integer"))
    };
    let rows = need_int(tags::ROWS, "Rows (0028,0010)")?;
    let cols = need_int(tags::COLUMNS, "Columns (0028,0011)")?;
    if rows <= 0 || cols <= 0 {
        return Err(bad(
            path,
            "Rows, Columns",
            format!("{rows} × {cols}: expected a positive image size"),
        ));
    }
    let spp = int(obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    if spp != 1 {
        return Err(bad(
            path,
            "SamplesPerPixel (0028,0002)",
            format!("{spp}: expected 1 (a grayscale CT slice)"),
        ));
    }
    let frames = int(obj, tags::NUMBER_OF_FRAMES).unwrap_or(1);
    if frames != 1 {
        return Err(bad(
            path,
            "NumberOfFrames (0028,0008)",
            format!(
                "{frames}: a multi-frame (enhanced) object; expected one slice per file \
                 (convert to a classic series first, e.g. `emf2sf` of dcm4che)"
            ),
        ));
    }
    let bits_allocated = need_int(tags::BITS_ALLOCATED, "BitsAllocated (0028,0100)")?;
    if bits_allocated != 8 && bits_allocated != 16 {
        return Err(bad(
            path,
            "BitsAllocated (0028,0100)",
            format!("{bits_allocated}: expected 8 or 16"),
        ));
    }
    let bits_stored = int(obj, tags::BITS_STORED).unwrap_or(bits_allocated);
    if !(1..=bits_allocated).contains(&bits_stored) {
        return Err(bad(
            path,
            "BitsStored (0028,0101)",
            format!("{bits_stored}: expected 1 – BitsAllocated ({bits_allocated})"),
        ));
    }
    let signed = match int(obj, tags::PIXEL_REPRESENTATION).unwrap_or(0) {
        0 => false,
        1 => true,
        other => {
            return Err(bad(
                path,
                "PixelRepresentation (0028,0103)",
                format!("{other}: expected 0 (unsigned) or 1 (two's complement)"),
            ))
        }
    };
    let spacing = floats(obj, tags::PIXEL_SPACING).ok_or_else(|| {
        bad(
            path,
            F_SPACING,
            "missing: expected the row and column spacing in mm (without it the voxel size is unknown)",
        )
    })?;
    if spacing.len() != 2 || spacing.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(bad(
            path,
            F_SPACING,
            format!("{spacing:?}: expected two positive lengths in mm"),
        ));
    }
    let ipp = floats(obj, tags::IMAGE_POSITION_PATIENT).ok_or_else(|| {
        bad(
            path,
            F_IPP,
            "missing: expected the patient-frame position of the slice's first voxel (mm)",
        )
    })?;
    if ipp.len() != 3 || ipp.iter().any(|v| !v.is_finite()) {
        return Err(bad(
            path,
            F_IPP,
            format!("{ipp:?}: expected three finite numbers (mm)"),
        ));
    }
    let iop = floats(obj, tags::IMAGE_ORIENTATION_PATIENT).ok_or_else(|| {
        bad(
            path,
            F_IOP,
            "missing: expected six direction cosines (row direction, column direction)",
        )
    })?;
    if iop.len() != 6 || iop.iter().any(|v| !v.is_finite()) {
        return Err(bad(
            path,
            F_IOP,
            format!("{iop:?}: expected six finite direction cosines"),
        ));
    }
    let slope = float(obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = float(obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    if !(slope.is_finite() && slope != 0.0 && intercept.is_finite()) {
        return Err(bad(
            path,
            "RescaleSlope (0028,1053), RescaleIntercept (0028,1052)",
            format!(
                "{slope}, {intercept}: expected a finite non-zero slope and a finite intercept"
            ),
        ));
    }
    let thickness_mm = float(obj, tags::SPACING_BETWEEN_SLICES)
        .or_else(|| float(obj, tags::SLICE_THICKNESS))
        .filter(|v| v.is_finite() && *v > 0.0);
    let series_uid = obj
        .element_opt(tags::SERIES_INSTANCE_UID)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok())
        .map(|s| s.trim_end_matches(['\0', ' ']).to_string())
        .unwrap_or_default();
    Ok(Header {
        path: path.to_path_buf(),
        series_uid,
        rows: rows as usize,
        cols: cols as usize,
        pixel_spacing_mm: [spacing[0], spacing[1]],
        ipp_mm: [ipp[0], ipp[1], ipp[2]],
        iop: std::array::from_fn(|a| iop[a]),
        slope,
        intercept,
        bits_allocated: bits_allocated as u16,
        bits_stored: bits_stored as u16,
        signed,
        thickness_mm,
        big_endian: ts == EXPLICIT_VR_BIG_ENDIAN,
    })
}

fn read_header(path: &Path) -> Result<Header> {
    let bytes = crate::limits::read_bytes(path, MemoryBudget::default())?;
    // The parser allocates each value's declared length: check them all first.
    super::dicom_lengths::check(path, &bytes)?;
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .from_reader(&bytes[..])
        .map_err(|e| unreadable(path, e))?;
    header_of(path, &obj)
}

/// Decodes one slice's pixel data into HU (i fastest, then j).
fn read_slice(h: &Header, budget: MemoryBudget) -> Result<Vec<f32>> {
    let path = &h.path;
    let bytes = crate::limits::read_bytes(path, budget)?;
    super::dicom_lengths::check(path, &bytes)?;
    let obj = OpenFileOptions::new()
        .from_reader(&bytes[..])
        .map_err(|e| unreadable(path, e))?;
    let now = header_of(path, &obj)?;
    if (now.rows, now.cols, now.bits_allocated) != (h.rows, h.cols, h.bits_allocated) {
        return Err(bad(
            path,
            "Rows, Columns",
            "changed while the series was read",
        ));
    }
    let n = h.rows * h.cols;
    let el = obj.element(tags::PIXEL_DATA).map_err(|_| {
        bad(
            path,
            "PixelData (7FE0,0010)",
            "missing: expected the slice's pixels (a truncated file?)",
        )
    })?;
    let sample = |raw: u32| -> f64 {
        let bits = h.bits_stored as u32;
        let masked = if bits >= 32 {
            raw
        } else {
            raw & ((1u32 << bits) - 1)
        };
        let v = if h.signed && bits < 32 && masked & (1 << (bits - 1)) != 0 {
            masked as i64 - (1i64 << bits)
        } else {
            masked as i64
        };
        h.slope * v as f64 + h.intercept
    };
    let expected = n * h.bits_allocated as usize / 8;
    let short = |got: usize| {
        bad(
            path,
            "PixelData (7FE0,0010)",
            format!(
                "{got} bytes, expected Rows × Columns × BitsAllocated/8 = {} × {} × {} = {expected} \
                 (a truncated file?)",
                h.rows,
                h.cols,
                h.bits_allocated / 8
            ),
        )
    };
    let out: Vec<f32> = match (el.value(), h.bits_allocated) {
        (Value::Primitive(PrimitiveValue::U16(v)), 16) => {
            if v.len() < n {
                return Err(short(2 * v.len()));
            }
            v[..n].iter().map(|&s| sample(s as u32) as f32).collect()
        }
        (Value::Primitive(PrimitiveValue::I16(v)), 16) => {
            if v.len() < n {
                return Err(short(2 * v.len()));
            }
            v[..n]
                .iter()
                .map(|&s| sample(s as u16 as u32) as f32)
                .collect()
        }
        (Value::Primitive(PrimitiveValue::U8(v)), 16) => {
            if v.len() < expected {
                return Err(short(v.len()));
            }
            crate::limits::u16s(&v[..expected], h.big_endian)
                .into_iter()
                .map(|s| sample(s as u32) as f32)
                .collect()
        }
        (Value::Primitive(PrimitiveValue::U8(v)), 8) => {
            if v.len() < n {
                return Err(short(v.len()));
            }
            v[..n].iter().map(|&s| sample(s as u32) as f32).collect()
        }
        (Value::PixelSequence(_), _) => {
            return Err(bad(
                path,
                "PixelData (7FE0,0010)",
                "encapsulated (compressed) pixel data; expected native pixels",
            ))
        }
        (other, _) => {
            return Err(bad(
                path,
                "PixelData (7FE0,0010)",
                format!(
                    "value of type {:?} with BitsAllocated {}; expected native 8- or 16-bit pixels",
                    other.value_type(),
                    h.bits_allocated
                ),
            ))
        }
    };
    Ok(out)
}

/// The geometry of a series, from the headers alone.
struct Geometry {
    headers: Vec<Header>,
    dims: [usize; 3],
    spacing_m: [f64; 3],
    first_centre_m: [f64; 3],
    axes: [[f64; 3]; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn scan(path: &Path) -> Result<Geometry> {
    let (files, what) = if path.is_dir() {
        (dicom_files(path)?, path.to_path_buf())
    } else {
        (vec![path.to_path_buf()], path.to_path_buf())
    };
    if files.is_empty() {
        return Err(bad(
            &what,
            "DICOM files",
            "none in the folder (expected .dcm files, or files with the DICM magic)",
        ));
    }
    let mut headers: Vec<Header> = files
        .par_iter()
        .map(|f| read_header(f))
        .collect::<Result<_>>()?;
    // One series.
    let mut uids: Vec<(String, usize, PathBuf)> = Vec::new();
    for h in &headers {
        match uids.iter_mut().find(|u| u.0 == h.series_uid) {
            Some(u) => u.1 += 1,
            None => uids.push((h.series_uid.clone(), 1, h.path.clone())),
        }
    }
    if uids.len() > 1 {
        let list: Vec<String> = uids
            .iter()
            .map(|(u, n, p)| format!("{u} ({n} files, e.g. {})", p.display()))
            .collect();
        return Err(bad(
            &what,
            "SeriesInstanceUID (0020,000E)",
            format!(
                "the folder mixes {} series: {}; expected one series per folder (move each to its own folder)",
                uids.len(),
                list.join("; ")
            ),
        ));
    }
    // One image size, spacing, orientation and pixel format.
    let h0 = headers[0].clone();
    for h in &headers[1..] {
        let differs = |field: &str, a: String, b: String| {
            bad(
                &h.path,
                field,
                format!(
                    "{a}, but {} has {b}: expected one value in the whole series",
                    h0.path.display()
                ),
            )
        };
        if (h.rows, h.cols) != (h0.rows, h0.cols) {
            return Err(differs(
                "Rows, Columns",
                format!("{} × {}", h.rows, h.cols),
                format!("{} × {}", h0.rows, h0.cols),
            ));
        }
        if (0..2).any(|a| {
            (h.pixel_spacing_mm[a] - h0.pixel_spacing_mm[a]).abs()
                > SPACING_REL_TOL * h0.pixel_spacing_mm[a]
        }) {
            return Err(differs(
                F_SPACING,
                format!("{:?} mm", h.pixel_spacing_mm),
                format!("{:?} mm", h0.pixel_spacing_mm),
            ));
        }
        if (0..6).any(|a| (h.iop[a] - h0.iop[a]).abs() > ORIENTATION_TOL) {
            return Err(differs(
                F_IOP,
                format!("{:?}", h.iop),
                format!("{:?}", h0.iop),
            ));
        }
        if (h.bits_allocated, h.signed) != (h0.bits_allocated, h0.signed) {
            return Err(differs(
                "BitsAllocated, PixelRepresentation",
                format!("{}, {}", h.bits_allocated, h.signed as u8),
                format!("{}, {}", h0.bits_allocated, h0.signed as u8),
            ));
        }
    }
    // Orientation: orthonormal r, c; n = r × c.
    let r = [h0.iop[0], h0.iop[1], h0.iop[2]];
    let c = [h0.iop[3], h0.iop[4], h0.iop[5]];
    let norm = |v: [f64; 3]| dot(v, v).sqrt();
    if (norm(r) - 1.0).abs() > ORIENTATION_TOL
        || (norm(c) - 1.0).abs() > ORIENTATION_TOL
        || dot(r, c).abs() > ORIENTATION_TOL
    {
        return Err(bad(
            &h0.path,
            F_IOP,
            format!(
                "{:?}: expected two orthogonal unit vectors (|r| = {:.6}, |c| = {:.6}, r·c = {:.2e})",
                h0.iop,
                norm(r),
                norm(c),
                dot(r, c)
            ),
        ));
    }
    let n = [
        r[1] * c[2] - r[2] * c[1],
        r[2] * c[0] - r[0] * c[2],
        r[0] * c[1] - r[1] * c[0],
    ];
    // Slice order along n.
    headers.sort_by(|a, b| dot(a.ipp_mm, n).total_cmp(&dot(b.ipp_mm, n)));
    let s: Vec<f64> = headers.iter().map(|h| dot(h.ipp_mm, n)).collect();
    let slice_mm = if headers.len() == 1 {
        h0.thickness_mm.ok_or_else(|| {
            bad(
                &h0.path,
                "SpacingBetweenSlices (0018,0088), SliceThickness (0018,0050)",
                "missing: a single slice needs one of them for its thickness (mm)",
            )
        })?
    } else {
        let gaps: Vec<f64> = s.windows(2).map(|w| w[1] - w[0]).collect();
        if let Some(k) = gaps
            .iter()
            .position(|&g| g <= SPACING_REL_TOL * h0.pixel_spacing_mm[0])
        {
            return Err(bad(
                &headers[k + 1].path,
                F_IPP,
                format!(
                    "at the same slice position ({:.6} mm along the normal) as {}: a duplicated \
                     file or two series in one folder; expected one file per slice",
                    s[k],
                    headers[k].path.display()
                ),
            ));
        }
        let mean = (s[s.len() - 1] - s[0]) / gaps.len() as f64;
        let (worst, dev) = gaps
            .iter()
            .enumerate()
            .map(|(k, g)| (k, (g - mean).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        if dev > SPACING_REL_TOL * mean {
            let (lo, hi) = gaps
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), &g| (l.min(g), h.max(g)));
            return Err(bad(
                &what,
                F_IPP,
                format!(
                    "uneven slice spacing: the gap between {} and {} is {:.6} mm, but the \
                     mean gap is {mean:.6} mm (gaps range {lo:.6} – {hi:.6} mm over {} slices); \
                     a missing slice or a series of mixed spacing; expected equal gaps \
                     (within {} %)",
                    headers[worst].path.display(),
                    headers[worst + 1].path.display(),
                    gaps[worst],
                    headers.len(),
                    SPACING_REL_TOL * 100.0
                ),
            ));
        }
        // Slices stacked straight along n (no gantry tilt): in-plane offsets agree.
        let p0 = headers[0].ipp_mm;
        for h in &headers[1..] {
            let d = [
                h.ipp_mm[0] - p0[0],
                h.ipp_mm[1] - p0[1],
                h.ipp_mm[2] - p0[2],
            ];
            let (dr, dc) = (dot(d, r), dot(d, c));
            if dr.abs().max(dc.abs()) > 0.01 * h0.pixel_spacing_mm[0].min(h0.pixel_spacing_mm[1]) {
                return Err(bad(
                    &h.path,
                    F_IPP,
                    format!(
                        "shifted in-plane by ({dr:.4}, {dc:.4}) mm from {} (a tilted-gantry or \
                         sheared series); expected slices stacked along the normal",
                        headers[0].path.display()
                    ),
                ));
            }
        }
        mean
    };
    let spacing_m = [
        h0.pixel_spacing_mm[1] * 1e-3,
        h0.pixel_spacing_mm[0] * 1e-3,
        slice_mm * 1e-3,
    ];
    check_voxel_size(&h0.path, F_SPACING, spacing_m[0])?;
    check_voxel_size(&h0.path, F_SPACING, spacing_m[1])?;
    check_voxel_size(
        &what,
        "slice spacing (from ImagePositionPatient)",
        spacing_m[2],
    )?;
    let dims = [h0.cols, h0.rows, headers.len()];
    let first_centre_m = headers[0].ipp_mm.map(|v| v * 1e-3);
    Ok(Geometry {
        headers,
        dims,
        spacing_m,
        first_centre_m,
        axes: [r, c, n],
    })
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
        bad(
            &p,
            "sidecar",
            format!(
                "{e} (a DICOM folder's {SIDECAR} holds tissue_threshold_hu and landmark_threshold_hu)"
            ),
        )
    })?;
    Ok(Some(GrayThresholds {
        tissue_min: s.tissue_threshold_hu,
        landmark_min: s.landmark_threshold_hu,
    }))
}

/// Reads a DICOM series as a labelled [`Volume`] (default memory budget); `thresholds`
/// (HU) override those of `volume.json`.
pub fn read(path: &Path, thresholds: Option<GrayThresholds>) -> Result<Volume> {
    read_with_budget(path, thresholds, MemoryBudget::default())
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
