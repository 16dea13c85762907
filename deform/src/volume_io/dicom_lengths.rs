//! Every declared element length of a DICOM file checked against the bytes the file
//! holds, before the DICOM parser sees it (issue 17: sizes read from a file are checked
//! before anything is allocated). `dicom-object` reserves and zero-fills each value's
//! declared length before reading it, so one corrupt length field of a 40 kB slice made
//! it allocate up to 4 GB.
//!
//! The walk is flat: it steps over primitive values and *into* sequences, items and
//! encapsulated pixel data (whose fragments it steps over), so every length of the file,
//! nested or not, is compared with what remains after it. Encodings (PS3.5 §7.1): the
//! file meta group is explicit VR little endian; the data set follows the transfer
//! syntax — implicit VR little endian, explicit VR little or big endian; deflated data
//! sets are not walked (their lengths refer to the inflated stream) and are refused by
//! the reader anyway.

use crate::error::{DeformError, Result};
use std::path::Path;

const IMPLICIT_VR_LE: &str = "1.2.840.10008.1.2";
const EXPLICIT_VR_BE: &str = "1.2.840.10008.1.2.2";
const DEFLATED_LE: &str = "1.2.840.10008.1.2.1.99";
const UNDEFINED: u32 = 0xFFFF_FFFF;
/// VRs whose explicit encoding has a 2-byte length (PS3.5 §7.1.2).
const SHORT_VRS: [&[u8; 2]; 21] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN",
    b"SH", b"SL", b"SS", b"ST", b"TM", b"UI", b"UL", b"US",
];
/// VRs with 2 reserved bytes and a 4-byte length (PS3.5 §7.1.2, 2024 edition). Any other
/// VR is refused: the walk and the parser could read its header differently, and then
/// the parser meets lengths the walk never checked (a flipped VR byte of a 39 kB slice
/// made it hold 775 MB).
const LONG_VRS: [&[u8; 2]; 13] = [
    b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN", b"UR", b"UT", b"UV",
];

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Implicit,
    Explicit { big_endian: bool },
}

/// Checks the element lengths of the DICOM file `bytes` (read from `path`): `Ok` when
/// every defined length fits in the bytes after its header, else an error naming the
/// element's tag, its declared length and what remains. Files without the `DICM` magic
/// (at byte 128 or 0) are left to the parser, which refuses them.
pub fn check(path: &Path, bytes: &[u8]) -> Result<()> {
    // The magic after the 128-byte preamble, or at the start (no preamble), as the
    // parser looks for it.
    let mut pos = if bytes.len() >= 132 && &bytes[128..132] == b"DICM" {
        132
    } else if bytes.len() >= 4 && &bytes[..4] == b"DICM" {
        4
    } else {
        return Ok(());
    };
    let mut ts = String::new();
    // The meta group: explicit VR little endian, while the group is 0002.
    while pos + 4 <= bytes.len() && u16::from_le_bytes([bytes[pos], bytes[pos + 1]]) == 2 {
        let (tag, len, value_at) =
            header(path, bytes, pos, Encoding::Explicit { big_endian: false })?;
        let end = value_end(path, bytes, tag, len, value_at)?;
        if tag == (0x0002, 0x0010) {
            ts = String::from_utf8_lossy(&bytes[value_at..end])
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        pos = end;
    }
    let encoding = match ts.as_str() {
        DEFLATED_LE => return Ok(()),
        IMPLICIT_VR_LE => Encoding::Implicit,
        EXPLICIT_VR_BE => Encoding::Explicit { big_endian: true },
        _ => Encoding::Explicit { big_endian: false },
    };
    let mut in_pixel_fragments = false;
    while pos < bytes.len() {
        let (tag, len, value_at) = header(path, bytes, pos, encoding)?;
        pos = match tag {
            // Item, item delimiter, sequence delimiter: always tag + 4-byte length.
            (0xFFFE, 0xE0DD) => {
                in_pixel_fragments = false;
                value_at
            }
            (0xFFFE, 0xE000) if in_pixel_fragments => value_end(path, bytes, tag, len, value_at)?,
            (0xFFFE, _) => {
                if len != UNDEFINED {
                    value_end(path, bytes, tag, len, value_at)?;
                }
                value_at
            }
            _ if len == UNDEFINED => {
                // A sequence, or encapsulated pixel data whose items are raw fragments.
                in_pixel_fragments = tag == (0x7FE0, 0x0010);
                value_at
            }
            _ if is_sequence(bytes, pos, tag, encoding) => {
                value_end(path, bytes, tag, len, value_at)?;
                value_at
            }
            _ => {
                check_value_size(path, bytes, pos, tag, len, encoding)?;
                value_end(path, bytes, tag, len, value_at)?
            }
        };
    }
    Ok(())
}

/// Bytes per value of the binary VRs of fixed size (PS3.5 §6.2).
fn value_size(vr: &[u8; 2]) -> Option<u32> {
    match vr {
        b"SS" | b"US" | b"OW" => Some(2),
        b"SL" | b"UL" | b"FL" | b"AT" | b"OF" | b"OL" => Some(4),
        b"FD" | b"SV" | b"UV" | b"OD" | b"OV" => Some(8),
        _ => None,
    }
}

/// A binary value whose length is not a multiple of its value size is refused: the
/// parser reads whole values only and would then take the next header from the wrong
/// byte (a length 4 → 122 of an `SL` made it read text as a 775 MB `OB` length).
fn check_value_size(
    path: &Path,
    bytes: &[u8],
    pos: usize,
    tag: (u16, u16),
    len: u32,
    enc: Encoding,
) -> Result<()> {
    let Some(vr) = element_vr(bytes, pos, tag, enc) else {
        return Ok(());
    };
    match value_size(&vr) {
        Some(size) if !len.is_multiple_of(size) => Err(DeformError::bad_file(
            path,
            format!("element ({:04X},{:04X}) at byte {pos}", tag.0, tag.1),
            format!(
                "declares {len} bytes of {} values, which are {size} bytes each: a corrupt \
                 length field?",
                String::from_utf8_lossy(&vr)
            ),
        )),
        _ => Ok(()),
    }
}

/// The VR of the element at `pos`: written in explicit encodings; in the implicit one,
/// the standard dictionary's VR of its tag when it has exactly one (`None` otherwise).
fn element_vr(bytes: &[u8], pos: usize, tag: (u16, u16), encoding: Encoding) -> Option<[u8; 2]> {
    match encoding {
        Encoding::Explicit { .. } => Some([bytes[pos + 4], bytes[pos + 5]]),
        Encoding::Implicit => {
            use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry};
            let vr = dicom_dictionary_std::StandardDataDictionary
                .by_tag(dicom_core::Tag(tag.0, tag.1))?
                .vr()
                .exact()?;
            let b = vr.to_bytes();
            Some([b[0], b[1]])
        }
    }
}

/// Whether the element at `pos` is a sequence (no dictionary VR that may be SQ is
/// ambiguous, so the exact VR decides).
fn is_sequence(bytes: &[u8], pos: usize, tag: (u16, u16), encoding: Encoding) -> bool {
    element_vr(bytes, pos, tag, encoding) == Some(*b"SQ")
}

/// The element header at `pos`: (tag, declared length, offset of the value).
fn header(path: &Path, b: &[u8], pos: usize, enc: Encoding) -> Result<((u16, u16), u32, usize)> {
    let big = enc == Encoding::Explicit { big_endian: true };
    let u16_at = |i: usize| {
        let p = [b[i], b[i + 1]];
        if big {
            u16::from_be_bytes(p)
        } else {
            u16::from_le_bytes(p)
        }
    };
    let u32_at = |i: usize| {
        let p = [b[i], b[i + 1], b[i + 2], b[i + 3]];
        if big {
            u32::from_be_bytes(p)
        } else {
            u32::from_le_bytes(p)
        }
    };
    let truncated = |need: usize| {
        DeformError::bad_file(
            path,
            format!("element header at byte {pos}"),
            format!(
                "needs {need} bytes, the file has {} after it (a truncated file?)",
                b.len() - pos
            ),
        )
    };
    if pos + 8 > b.len() {
        return Err(truncated(8));
    }
    let tag = (u16_at(pos), u16_at(pos + 2));
    if tag.0 == 0xFFFE || enc == Encoding::Implicit {
        return Ok((tag, u32_at(pos + 4), pos + 8));
    }
    let vr = [b[pos + 4], b[pos + 5]];
    if SHORT_VRS.iter().any(|v| **v == vr) {
        Ok((tag, u16_at(pos + 6) as u32, pos + 8))
    } else if !LONG_VRS.iter().any(|v| **v == vr) {
        Err(DeformError::bad_file(
            path,
            format!("element ({:04X},{:04X}) at byte {pos}", tag.0, tag.1),
            format!(
                "value representation `{}` is not a DICOM VR (expected e.g. US, OW, SQ): a \
                 corrupt file?",
                String::from_utf8_lossy(&vr).escape_debug()
            ),
        ))
    } else {
        if pos + 12 > b.len() {
            return Err(truncated(12));
        }
        Ok((tag, u32_at(pos + 8), pos + 12))
    }
}

/// The end of a value of defined length `len` starting at `value_at`, refused when it
/// lies beyond the file (or the length is undefined where it must not be).
fn value_end(path: &Path, b: &[u8], tag: (u16, u16), len: u32, value_at: usize) -> Result<usize> {
    let remain = b.len() - value_at;
    if len == UNDEFINED || len as usize > remain {
        return Err(DeformError::bad_file(
            path,
            format!("element ({:04X},{:04X})", tag.0, tag.1),
            format!(
                "declares a value of {len} bytes, only {remain} bytes follow in the file \
                 (a corrupt length field or a truncated file?)"
            ),
        ));
    }
    Ok(value_at + len as usize)
}
