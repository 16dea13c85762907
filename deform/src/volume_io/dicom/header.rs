//! One DICOM file's header: the fields pinna needs, checked, without the pixel data.

// Index loops mirror the formulas (axes q, patient axes a).
#![allow(clippy::needless_range_loop)]

use super::{bad, unreadable, Header, EXPLICIT_VR_BIG_ENDIAN, F_IOP, F_IPP, F_SPACING};
use crate::error::Result;
use crate::limits::MemoryBudget;
use dicom_dictionary_std::{tags, uids};
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use std::path::Path;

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

pub(super) fn header_of(path: &Path, obj: &DefaultDicomObject) -> Result<Header> {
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

pub(super) fn read_header(path: &Path) -> Result<Header> {
    let bytes = crate::limits::read_bytes(path, MemoryBudget::default())?;
    // The parser allocates each value's declared length: check them all first.
    super::super::dicom_lengths::check(path, &bytes)?;
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .from_reader(&bytes[..])
        .map_err(|e| unreadable(path, e))?;
    header_of(path, &obj)
}
