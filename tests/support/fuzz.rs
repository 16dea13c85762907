//! What the parser property tests of issue 17 share (`deform/tests/fuzz_parsers.rs`,
//! `acoustics/tests/fuzz_readers.rs`, the CLI's `pipeline::fuzz_tests`): the case count,
//! byte-level mutations of a valid seed, hostile numbers, a scratch folder, structure-level
//! rewrites of an HDF5 file, and an allocation meter that checks "never an allocation
//! beyond the budget".
//!
//! Cases per property: `PINNA_FUZZ_CASES` (default 64, a few seconds in CI). Seeds are
//! random per run unless `PROPTEST_RNG_SEED` fixes them (`scripts/fuzz_campaign.sh` sets
//! one per run, so a run that aborts can be replayed). Each test crate uses only some of
//! these.
#![allow(dead_code)]

use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

pub fn cases() -> u32 {
    std::env::var("PINNA_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
}

pub fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        // Properties that skip impossible inputs (`prop_assume!`) may reject many.
        max_global_rejects: cases().saturating_mul(4).saturating_add(1024),
        // Shrinking long byte strings is slow and the failure is saved anyway.
        max_shrink_iters: 256,
        ..ProptestConfig::default()
    }
}

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
pub fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-fuzz-{name}-"))
        .tempdir()
        .unwrap()
}

/// One byte-level edit: (kind, position, byte).
pub fn edits() -> impl Strategy<Value = Vec<(u8, usize, u8)>> {
    prop::collection::vec((0u8..5, any::<usize>(), any::<u8>()), 0..8)
}

/// Applies `edits` to a copy of `seed`: flip, insert, delete, truncate, duplicate a run.
pub fn mutate(seed: &[u8], edits: &[(u8, usize, u8)]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for &(kind, pos, byte) in edits {
        let at = if b.is_empty() { 0 } else { pos % (b.len() + 1) };
        match kind {
            0 if at < b.len() => b[at] = byte,
            1 => b.insert(at, byte),
            2 if at < b.len() => {
                b.remove(at);
            }
            3 => b.truncate(at),
            4 => {
                // Duplicate a run: repeated header lines, doubled records.
                let end = (at + 1 + byte as usize).min(b.len());
                let run = b[at..end].to_vec();
                b.splice(at..at, run);
            }
            _ => {}
        }
    }
    b
}

/// Hostile numbers as text (also a TOML string and an empty array).
pub fn number_text() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("-1e308".to_string()),
        Just("1e309".to_string()),
        Just("1e-6".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("18446744073709551616".to_string()),
        Just("0".to_string()),
        Just("".to_string()),
        Just("\"auto\"".to_string()),
        Just("[]".to_string()),
    ]
}

// ------------------------------------------------------------------ allocation meter

thread_local! {
    // `const` initialisers and no destructors, so the allocator may touch them.
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

/// A global allocator that counts the live bytes of each thread and their peak. Install
/// it in a test crate with `#[global_allocator] static A: fuzz::Meter = fuzz::Meter;`.
/// It sees Rust's allocations only (not libhdf5's `malloc`); the campaign script records
/// each run's peak resident size for those.
pub struct Meter;

fn note(delta: isize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + delta;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

// SAFETY: every call is passed to `System` unchanged; only thread-local counters change.
unsafe impl GlobalAlloc for Meter {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            note(layout.size() as isize);
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            note(layout.size() as isize);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        note(-(layout.size() as isize));
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            note(new_size as isize - layout.size() as isize);
        }
        p
    }
}

/// Runs `f` and returns its value with the most bytes this thread held at once during it,
/// beyond what it held before (needs [`Meter`] installed; 0 otherwise).
pub fn peak_bytes_during<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let r = f();
    let peak = PEAK.with(Cell::get);
    (r, (peak - base).max(0) as usize)
}

/// Asserts (as a proptest failure, so the case is shrunk and saved) that `f` held at most
/// `limit` bytes at once.
pub fn within<R>(limit: usize, what: &str, f: impl FnOnce() -> R) -> Result<R, TestCaseError> {
    let (r, peak) = peak_bytes_during(f);
    if peak > limit {
        return Err(TestCaseError::fail(format!(
            "{what} held {peak} bytes at once; the limit is {limit}"
        )));
    }
    Ok(r)
}

// ------------------------------------------------------------------ HDF5 rewrites

/// One structure-level change to an HDF5 file: which object (index modulo the count),
/// what to do, and the hostile values to use.
#[derive(Clone, Debug)]
pub struct H5Edit {
    pub target: usize,
    pub action: H5Action,
}

#[derive(Clone, Debug)]
pub enum H5Action {
    /// Remove the dataset.
    DeleteDataset,
    /// Replace the dataset by one of this element type (0 u8, 1 u16, 2 i32, 3 f32, 4 f64)
    /// and shape, chunked and never written (the file stays a few kB however large).
    ReshapeDataset { dtype: u8, shape: Vec<usize> },
    /// Overwrite the dataset's values (same shape) with this value.
    FillDataset { value: f64 },
    /// Remove an attribute (of the root or of a dataset).
    DeleteAttribute,
    /// Replace an attribute by text.
    TextAttribute { text: String },
    /// Replace an attribute by numbers.
    NumberAttribute { values: Vec<f64> },
}

pub fn h5_edits() -> impl Strategy<Value = Vec<H5Edit>> {
    let hostile = prop_oneof![
        any::<f64>(),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-1e308),
        Just(0.0),
        Just(1e-3),
        Just(4e9),
    ];
    let text = prop_oneof![
        Just(String::new()),
        Just("spherical".to_string()),
        Just("cartesian".to_string()),
        Just("degree, degree, metre".to_string()),
        Just("metre".to_string()),
        Just("FreeFieldDirectivityTF".to_string()),
        Just("SimpleFreeFieldHRIR".to_string()),
        "[ -~]{0,40}",
    ];
    let action = prop_oneof![
        Just(H5Action::DeleteDataset),
        (
            0u8..5,
            prop::collection::vec(prop_oneof![0usize..5, 1usize..(1 << 30)], 0..4)
        )
            .prop_map(|(dtype, shape)| H5Action::ReshapeDataset { dtype, shape }),
        hostile
            .clone()
            .prop_map(|value| H5Action::FillDataset { value }),
        Just(H5Action::DeleteAttribute),
        text.prop_map(|text| H5Action::TextAttribute { text }),
        prop::collection::vec(hostile, 0..5)
            .prop_map(|values| H5Action::NumberAttribute { values }),
    ];
    prop::collection::vec((any::<usize>(), action), 1..4).prop_map(|v| {
        v.into_iter()
            .map(|(target, action)| H5Edit { target, action })
            .collect()
    })
}

/// Every dataset of `g`, recursively, as paths from the root.
fn dataset_paths(g: &hdf5::Group, prefix: &str, out: &mut Vec<String>) -> hdf5::Result<()> {
    for name in g.member_names()? {
        let path = format!("{prefix}/{name}");
        if let Ok(sub) = g.group(&name) {
            dataset_paths(&sub, &path, out)?;
        } else if g.dataset(&name).is_ok() {
            out.push(path);
        }
    }
    Ok(())
}

/// Applies `edits` to the HDF5 file at `path` in place. An edit the library refuses
/// (e.g. a chunked dataset of a zero-size shape) is skipped: the file stays valid HDF5.
pub fn rewrite_h5(path: &Path, edits: &[H5Edit]) -> hdf5::Result<()> {
    let f = hdf5::File::open_rw(path)?;
    for e in edits {
        let mut sets = Vec::new();
        dataset_paths(&f, "", &mut sets)?;
        let attr_owner = |k: usize| -> hdf5::Result<(hdf5::Location, String)> {
            // Owners: the root, then each dataset; the attribute is the k-th of its owner.
            let owners = 1 + sets.len();
            let loc: hdf5::Location = match k % owners {
                0 => {
                    let root: &hdf5::Location = &f;
                    root.clone()
                }
                i => {
                    let ds = f.dataset(&sets[i - 1])?;
                    let l: &hdf5::Location = &ds;
                    l.clone()
                }
            };
            let names = loc.attr_names()?;
            let name = if names.is_empty() {
                "units".to_string()
            } else {
                names[(k / owners) % names.len()].clone()
            };
            Ok((loc, name))
        };
        let _ = match &e.action {
            H5Action::DeleteDataset if !sets.is_empty() => f.unlink(&sets[e.target % sets.len()]),
            H5Action::ReshapeDataset { dtype, shape } if !sets.is_empty() => {
                let name = sets[e.target % sets.len()].clone();
                f.unlink(&name)?;
                let chunk: Vec<usize> = shape.iter().map(|&n| n.clamp(1, 4)).collect();
                let n = shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d as u64));
                if n.is_none() {
                    continue; // the hdf5 crate overflows creating these
                }
                macro_rules! make {
                    ($t:ty) => {{
                        let b = f.new_dataset::<$t>().shape(shape.clone());
                        if shape.is_empty() || shape.contains(&0) {
                            b.create(name.as_str()).map(|_| ())
                        } else {
                            b.chunk(chunk).create(name.as_str()).map(|_| ())
                        }
                    }};
                }
                match dtype {
                    0 => make!(u8),
                    1 => make!(u16),
                    2 => make!(i32),
                    3 => make!(f32),
                    _ => make!(f64),
                }
            }
            H5Action::FillDataset { value } if !sets.is_empty() => {
                let ds = f.dataset(&sets[e.target % sets.len()])?;
                let n = ds.size();
                if n <= 1 << 16 && ds.dtype()?.is::<f64>() {
                    ds.write_raw(&vec![*value; n])
                } else {
                    Ok(())
                }
            }
            H5Action::DeleteAttribute => {
                let (loc, name) = attr_owner(e.target)?;
                loc.delete_attr(&name)
            }
            H5Action::TextAttribute { text } => {
                let (loc, name) = attr_owner(e.target)?;
                let _ = loc.delete_attr(&name);
                let Ok(v) = text.parse::<hdf5::types::VarLenUnicode>() else {
                    continue;
                };
                loc.new_attr::<hdf5::types::VarLenUnicode>()
                    .create(name.as_str())
                    .and_then(|a| a.write_scalar(&v))
            }
            H5Action::NumberAttribute { values } => {
                let (loc, name) = attr_owner(e.target)?;
                let _ = loc.delete_attr(&name);
                loc.new_attr::<f64>()
                    .shape(values.len())
                    .create(name.as_str())
                    .and_then(|a| a.write_raw(values))
            }
            _ => Ok(()),
        };
    }
    Ok(())
}
