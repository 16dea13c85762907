//! Hostile input at the file boundary: sizes checked before allocation, only regular
//! files read, harmless text encodings accepted, and values off by a unit factor named.
//!
//! * **Memory budget.** Every size a reader takes from a file (an HDF5 dataset shape,
//!   an NRRD `sizes` line, a PLY element count, a voxel grid implied by a mesh's
//!   extent) is turned into the bytes it would allocate and compared with a
//!   [`MemoryBudget`] *before* anything is allocated; the error names the file, the
//!   field and the size.
//! * **Regular files only.** [`read_bytes`] refuses FIFOs, devices and folders (an NRRD
//!   whose `data file:` is `/dev/urandom` would otherwise read forever) and files larger
//!   than the budget.
//! * **Text.** [`read_text`] accepts a UTF-8 byte-order mark (spreadsheets write one),
//!   UTF-16 with a byte-order mark, and CRLF line ends (callers use `str::lines`).
//! * **Unit slips.** [`unit_slip`] says "did you mean …" when a value is implausible in
//!   its unit but plausible after a factor 10³ or 10⁻³.

use crate::error::{DeformError, Result};
use std::io::Read;
use std::path::Path;

/// Default share of the available memory a reader may use.
const DEFAULT_SHARE: f64 = 0.8;

/// Budget when `/proc/meminfo` cannot be read, bytes.
const FALLBACK_BYTES: u64 = 8_000_000_000;

/// How many bytes a reader may allocate for one input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBudget {
    /// Bytes.
    pub bytes: u64,
}

impl Default for MemoryBudget {
    /// 80 % of the available memory (`MemAvailable` in `/proc/meminfo`), or 8 GB when it
    /// cannot be read.
    fn default() -> Self {
        let bytes =
            available_memory_bytes().map_or(FALLBACK_BYTES, |b| (b as f64 * DEFAULT_SHARE) as u64);
        MemoryBudget { bytes }
    }
}

/// Available memory from `/proc/meminfo`, bytes, if readable.
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// `bytes` as a short human-readable size (decimal units).
pub fn human_bytes(bytes: f64) -> String {
    const UNITS: [&str; 6] = ["B", "kB", "MB", "GB", "TB", "PB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{v:.0} {}", UNITS[u])
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

impl MemoryBudget {
    /// A budget of `bytes`.
    pub fn bytes(bytes: u64) -> Self {
        MemoryBudget { bytes }
    }

    /// `count` items of `item_bytes` each, as declared by `field` of `path` (`what`
    /// says what they are, e.g. "4096 × 4096 × 4096 voxels"): an error when the product
    /// overflows or exceeds the budget.
    pub fn check(
        &self,
        path: &Path,
        field: &str,
        what: &str,
        count: u128,
        item_bytes: u128,
    ) -> Result<()> {
        let need = count.checked_mul(item_bytes);
        match need {
            Some(b) if b <= self.bytes as u128 => Ok(()),
            _ => Err(DeformError::bad_file(
                path,
                field,
                format!(
                    "declares {what} = {}, more than the memory budget of {} \
                     (the file is corrupt, or give a smaller input)",
                    need.map_or("more than 2^128 bytes".to_string(), |b| human_bytes(
                        b as f64
                    )),
                    human_bytes(self.bytes as f64)
                ),
            )),
        }
    }

    /// The shape of `dataset` (called `name` in the HDF5 file `path`), checked before it
    /// is read into values of `T`: its declared element count × `size_of::<T>()` must fit
    /// in the budget. A chunked dataset that was never written can declare terabytes in
    /// a file of a kilobyte, and reading it would abort on the allocation; the error
    /// names the file, the dataset and the size instead.
    pub fn check_dataset<T>(
        &self,
        path: &Path,
        name: &str,
        dataset: &hdf5::Dataset,
    ) -> Result<Vec<usize>> {
        let shape = dataset.shape();
        let count = product(&shape);
        self.check(
            path,
            name,
            &format!("shape {shape:?} ({count} values)"),
            count,
            std::mem::size_of::<T>() as u128,
        )?;
        Ok(shape)
    }
}

/// Product of `dims` as u128 (no overflow for up to four u64 factors).
pub fn product(dims: &[usize]) -> u128 {
    dims.iter().fold(1u128, |p, &d| p.saturating_mul(d as u128))
}

/// Refuses anything but a regular file (after following symlinks); returns its length.
/// A symlink loop or a missing file is an I/O error that says so.
pub fn regular_file_len(path: &Path) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|e| DeformError::io(path, e))?;
    let ft = meta.file_type();
    if !ft.is_file() {
        let kind = if ft.is_dir() {
            "a folder"
        } else {
            special_kind(&ft)
        };
        return Err(DeformError::bad_file(
            path,
            "file",
            format!("is {kind}, expected a regular file"),
        ));
    }
    Ok(meta.len())
}

#[cfg(unix)]
fn special_kind(ft: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_fifo() {
        "a FIFO (named pipe)"
    } else if ft.is_char_device() {
        "a character device"
    } else if ft.is_block_device() {
        "a block device"
    } else if ft.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

#[cfg(not(unix))]
fn special_kind(_: &std::fs::FileType) -> &'static str {
    "not a regular file"
}

/// Reads a regular file of at most `budget` bytes.
pub fn read_bytes(path: &Path, budget: MemoryBudget) -> Result<Vec<u8>> {
    let len = regular_file_len(path)?;
    budget.check(path, "file", "a file size", len as u128, 1)?;
    let mut out = Vec::with_capacity(len as usize);
    // `take`: a file that grows while it is read cannot exceed what was checked.
    std::fs::File::open(path)
        .map_err(|e| DeformError::io(path, e))?
        .take(len)
        .read_to_end(&mut out)
        .map_err(|e| DeformError::io(path, e))?;
    Ok(out)
}

/// Largest text file read (configs, CSV, JSON), bytes.
pub const MAX_TEXT_BYTES: u64 = 1 << 30;

/// Decodes text: UTF-8 with or without a byte-order mark, or UTF-16 LE/BE with one.
/// Invalid UTF-8 is an error naming the byte offset.
pub fn decode_text(bytes: &[u8], path: &Path) -> Result<String> {
    if let Some(rest) = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF]) {
        return utf8(rest, path, 3);
    }
    let utf16 = |rest: &[u8], big: bool| -> Result<String> {
        if !rest.len().is_multiple_of(2) {
            return Err(DeformError::bad_file(
                path,
                "encoding",
                "UTF-16 text with an odd number of bytes (truncated?)",
            ));
        }
        let units = u16s(rest, big);
        String::from_utf16(&units).map_err(|_| {
            DeformError::bad_file(path, "encoding", "invalid UTF-16 (unpaired surrogate)")
        })
    };
    if let Some(rest) = bytes.strip_prefix(&[0xFF, 0xFE]) {
        return utf16(rest, false);
    }
    if let Some(rest) = bytes.strip_prefix(&[0xFE, 0xFF]) {
        return utf16(rest, true);
    }
    utf8(bytes, path, 0)
}

/// The 16-bit words of `bytes` (pairs; an odd last byte is ignored), big- or little-endian.
pub fn u16s(bytes: &[u8], big: bool) -> Vec<u16> {
    bytes
        .chunks_exact(2)
        .map(|c| {
            if big {
                u16::from_be_bytes([c[0], c[1]])
            } else {
                u16::from_le_bytes([c[0], c[1]])
            }
        })
        .collect()
}

fn utf8(bytes: &[u8], path: &Path, offset: usize) -> Result<String> {
    match std::str::from_utf8(bytes) {
        Ok(s) => Ok(s.to_string()),
        Err(e) => Err(DeformError::bad_file(
            path,
            "encoding",
            format!(
                "not UTF-8 text (invalid byte at offset {}); save the file as UTF-8",
                e.valid_up_to() + offset
            ),
        )),
    }
}

/// Reads a text file (regular, at most [`MAX_TEXT_BYTES`]), see [`decode_text`].
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read_bytes(path, MemoryBudget::bytes(MAX_TEXT_BYTES))?;
    decode_text(&bytes, path)
}

/// When `value` (in `unit`) lies outside `plausible` but `value × 10³` or
/// `value × 10⁻³` lies inside, the sentence "did you mean …?" naming it; else `None`.
/// `unit` is the unit's symbol, e.g. "mm" or "m".
pub fn unit_slip(
    value: f64,
    plausible: std::ops::RangeInclusive<f64>,
    unit: &str,
) -> Option<String> {
    if !value.is_finite() || plausible.contains(&value.abs()) {
        return None;
    }
    [1e3, 1e-3, 1e6, 1e-6]
        .into_iter()
        .map(|f| value * f)
        .find(|v| plausible.contains(&v.abs()))
        .map(|v| format!("did you mean {} {unit}?", short(v)))
}

/// A number without float noise (`0.4`, not `0.39999999999999997`).
pub fn short(v: f64) -> String {
    let s = format!("{v:.6e}");
    let parsed: f64 = s.parse().unwrap_or(v);
    format!("{parsed}")
}

/// Plausible CT voxel edges, metres: 0.5 µm to 5 mm (micro-CT of an ear to a coarse
/// clinical scan).
pub const VOXEL_SIZE_M: std::ops::RangeInclusive<f64> = 5e-7..=5e-3;

/// Checks a voxel edge read from `field` of `path` (metres): finite, positive and
/// plausible, else an error with the likely unit.
pub fn check_voxel_size(path: &Path, field: &str, h_m: f64) -> Result<()> {
    if !(h_m.is_finite() && h_m > 0.0) {
        return Err(DeformError::bad_file(
            path,
            field,
            format!("expected a positive length in metres, got {h_m}"),
        ));
    }
    if !VOXEL_SIZE_M.contains(&h_m) {
        let hint = unit_slip(h_m, VOXEL_SIZE_M, "m")
            .map(|s| {
                let unit = if h_m > *VOXEL_SIZE_M.end() {
                    "millimetres"
                } else {
                    "a smaller unit"
                };
                format!(": that looks like {unit}; {s}")
            })
            .unwrap_or_default();
        return Err(DeformError::bad_file(
            path,
            field,
            format!(
                "voxel edge {h_m} m is outside the plausible {} – {} m{hint}",
                VOXEL_SIZE_M.start(),
                VOXEL_SIZE_M.end()
            ),
        ));
    }
    Ok(())
}

/// Checks that `point` (metres) lies within twice the box size (at least 5 mm) of the
/// axis-aligned box of `points` (metres): a source or patch centre far outside the geometry it belongs to is
/// a wrong unit or a wrong frame. The message says how far, and when `point × 10⁻³`
/// lies near the box, that millimetres were probably given. `Ok` without points.
pub fn check_point_near(
    point: [f64; 3],
    points: impl IntoIterator<Item = [f64; 3]>,
) -> std::result::Result<(), String> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    if !lo.iter().chain(&hi).all(|v| v.is_finite()) {
        return Ok(());
    }
    let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    let distance = |q: [f64; 3]| {
        (0..3)
            .map(|a| (lo[a] - q[a]).max(q[a] - hi[a]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let reach = (2.0 * size).max(5e-3);
    let d = distance(point);
    if d <= reach {
        return Ok(());
    }
    let mm = point.map(|v| v * 1e-3);
    let hint = if distance(mm) <= reach {
        format!(
            "; that looks like millimetres: did you mean {},{},{} (metres)?",
            short(mm[0]),
            short(mm[1]),
            short(mm[2])
        )
    } else {
        String::new()
    };
    Err(format!(
        "({}, {}, {}) m lies {d:.3e} m from the geometry, whose box is \
         ({:.4}, {:.4}, {:.4})–({:.4}, {:.4}, {:.4}) m ({size:.3e} m across); expected a point \
         within {:.3e} m of it{hint}",
        point[0], point[1], point[2], lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], reach
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bom_and_utf16_decode_to_the_same_text() {
        let p = Path::new("t.csv");
        let plain = "frame,id\n0,a\n";
        let mut bom = vec![0xEF, 0xBB, 0xBF];
        bom.extend_from_slice(plain.as_bytes());
        assert_eq!(decode_text(&bom, p).unwrap(), plain);
        let mut le = vec![0xFF, 0xFE];
        le.extend(plain.encode_utf16().flat_map(|u| u.to_le_bytes()));
        assert_eq!(decode_text(&le, p).unwrap(), plain);
        let mut be = vec![0xFE, 0xFF];
        be.extend(plain.encode_utf16().flat_map(|u| u.to_be_bytes()));
        assert_eq!(decode_text(&be, p).unwrap(), plain);
        let e = decode_text(&[b'a', 0xC3], p).unwrap_err().to_string();
        assert!(e.contains("offset 1"), "{e}");
    }

    #[test]
    fn unit_slip_suggests_the_factor() {
        assert_eq!(
            unit_slip(0.0004, 0.01..=1.0, "mm").as_deref(),
            Some("did you mean 0.4 mm?")
        );
        assert_eq!(unit_slip(0.4, 0.01..=1.0, "mm"), None);
        assert_eq!(unit_slip(1e-12, 0.01..=1.0, "mm"), None);
    }

    #[test]
    fn budget_names_field_and_size() {
        let b = MemoryBudget::bytes(1000);
        assert!(b.check(Path::new("f"), "x", "n", 10, 100).is_ok());
        let e = b
            .check(Path::new("f.h5"), "/volume", "4096³ voxels", 1 << 36, 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("f.h5") && e.contains("/volume") && e.contains("137.4 GB"),
            "{e}"
        );
        assert!(b
            .check(Path::new("f"), "x", "n", u128::MAX, 2)
            .unwrap_err()
            .to_string()
            .contains("2^128"));
    }

    #[test]
    fn far_point_is_refused_and_millimetres_named() {
        let ear = [[0.0, 0.0, 0.0], [0.01, 0.01, 0.022]];
        assert!(check_point_near([0.0, 0.0, 0.002], ear).is_ok());
        let e = check_point_near([0.0, 0.0, 2.0], ear).unwrap_err();
        assert!(e.contains("millimetres") && e.contains("0,0,0.002"), "{e}");
        let e = check_point_near([500.0, 0.0, 0.0], ear).unwrap_err();
        assert!(!e.contains("millimetres"), "{e}");
    }

    #[test]
    fn voxel_size_in_millimetres_is_named() {
        let e = check_voxel_size(Path::new("ct.h5"), "/volume@voxel_size_m", 0.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("millimetres") && e.contains("0.0003 m"), "{e}");
        assert!(check_voxel_size(Path::new("ct.h5"), "v", 3e-4).is_ok());
    }

    #[cfg(unix)]
    #[test]
    fn devices_and_folders_are_refused() {
        let e = read_bytes(Path::new("/dev/urandom"), MemoryBudget::bytes(1 << 20))
            .unwrap_err()
            .to_string();
        assert!(e.contains("character device"), "{e}");
        let e = read_text(Path::new("/")).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
    }
}
