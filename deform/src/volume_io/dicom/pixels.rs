//! One slice's pixel data as Hounsfield units.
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

// Index loops mirror the formulas (axes q, patient axes a).
#![allow(clippy::needless_range_loop)]

use super::header::header_of;
use super::{bad, unreadable, Header};
use crate::error::Result;
use crate::limits::MemoryBudget;
use dicom_core::value::{DicomValueType, PrimitiveValue, Value};
use dicom_dictionary_std::tags;
use dicom_object::OpenFileOptions;

/// Decodes one slice's pixel data into HU (i fastest, then j).
pub(super) fn read_slice(h: &Header, budget: MemoryBudget) -> Result<Vec<f32>> {
    let path = &h.path;
    let bytes = crate::limits::read_bytes(path, budget)?;
    super::super::dicom_lengths::check(path, &bytes)?;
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
