//! The geometry of a series from its headers alone: slice order, spacing and axes.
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

// Index loops mirror the formulas (axes q, patient axes a).
#![allow(clippy::needless_range_loop)]

use super::header::read_header;
use super::{
    bad, dicom_files, Geometry, Header, F_IOP, F_IPP, F_SPACING, ORIENTATION_TOL, SPACING_REL_TOL,
};
use crate::error::Result;
use crate::limits::check_voxel_size;
use nalgebra::Vector3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

pub(super) fn scan(path: &Path) -> Result<Geometry> {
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
    let r = Vector3::new(h0.iop[0], h0.iop[1], h0.iop[2]);
    let c = Vector3::new(h0.iop[3], h0.iop[4], h0.iop[5]);
    if (r.norm() - 1.0).abs() > ORIENTATION_TOL
        || (c.norm() - 1.0).abs() > ORIENTATION_TOL
        || r.dot(&c).abs() > ORIENTATION_TOL
    {
        return Err(bad(
            &h0.path,
            F_IOP,
            format!(
                "{:?}: expected two orthogonal unit vectors (|r| = {:.6}, |c| = {:.6}, r·c = {:.2e})",
                h0.iop,
                r.norm(),
                c.norm(),
                r.dot(&c)
            ),
        ));
    }
    let n = r.cross(&c);
    // Slice order along n.
    let along_n = |h: &Header| n.dot(&Vector3::from(h.ipp_mm));
    headers.sort_by(|a, b| along_n(a).total_cmp(&along_n(b)));
    let s: Vec<f64> = headers.iter().map(along_n).collect();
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
        let p0 = Vector3::from(headers[0].ipp_mm);
        for h in &headers[1..] {
            let d = Vector3::from(h.ipp_mm) - p0;
            let (dr, dc) = (d.dot(&r), d.dot(&c));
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
        axes: [r.into(), c.into(), n.into()],
    })
}
