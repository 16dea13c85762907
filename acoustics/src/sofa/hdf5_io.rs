//! The HDF5 plumbing the beampattern files share: errors from HDF5 calls, string
//! attributes, netCDF dimension scales (`H5DSset_scale`/`H5DSattach_scale` of Debian's
//! `libhdf5_hl`, called through `extern "C"` because hdf5-metno does not bind them),
//! lock-free opening and sized reads (both naming the file in their errors), and the
//! conversion of [`pinna_util::write_atomic`]'s errors.

use super::{Result, SofaError};
use hdf5_metno_sys as sys;
use std::ffi::CString;
use std::path::Path;

#[link(name = "hdf5_hl")]
extern "C" {
    fn H5DSset_scale(
        dsid: sys::h5i::hid_t,
        dimname: *const std::os::raw::c_char,
    ) -> sys::h5::herr_t;
    fn H5DSattach_scale(
        did: sys::h5i::hid_t,
        dsid: sys::h5i::hid_t,
        idx: std::os::raw::c_uint,
    ) -> sys::h5::herr_t;
}

/// `e` is the library's error, or for a raw C call that failed the name it was given.
pub(crate) fn h5err(
    path: &Path,
    action: &str,
    e: impl Into<Box<dyn std::error::Error + Send + Sync>>,
) -> SofaError {
    SofaError::Hdf5 {
        path: path.to_path_buf(),
        action: action.to_string(),
        source: e.into(),
    }
}

/// Writes a fixed-length (NC_CHAR-like) string attribute on an object.
pub(crate) fn write_str_attr(
    path: &Path,
    loc: sys::h5i::hid_t,
    name: &str,
    value: &str,
) -> Result<()> {
    let value = if value.is_empty() { "unknown" } else { value };
    let cname = CString::new(name).map_err(|e| h5err(path, "naming an attribute", e))?;
    let cval =
        CString::new(value).map_err(|e| h5err(path, &format!("writing attribute {name}"), e))?;
    let _lock = sys::LOCK.lock();
    // SAFETY: plain HDF5 C calls on ids owned by this function or by a live hdf5-metno
    // object; every id created here is closed before returning; the library lock is held.
    unsafe {
        let t = sys::h5t::H5Tcopy(*sys::h5t::H5T_C_S1);
        if t < 0 {
            return Err(h5err(path, "creating a string type", name));
        }
        sys::h5t::H5Tset_size(t, value.len());
        sys::h5t::H5Tset_strpad(t, sys::h5t::H5T_str_t::H5T_STR_NULLTERM);
        let s = sys::h5s::H5Screate(sys::h5s::H5S_class_t::H5S_SCALAR);
        let a = sys::h5a::H5Acreate2(
            loc,
            cname.as_ptr(),
            t,
            s,
            sys::h5p::H5P_DEFAULT,
            sys::h5p::H5P_DEFAULT,
        );
        let ok = a >= 0 && sys::h5a::H5Awrite(a, t, cval.as_ptr().cast()) >= 0;
        if a >= 0 {
            sys::h5a::H5Aclose(a);
        }
        sys::h5s::H5Sclose(s);
        sys::h5t::H5Tclose(t);
        if !ok {
            return Err(h5err(path, &format!("writing attribute {name}"), value));
        }
    }
    Ok(())
}

pub(super) fn set_scale(path: &Path, ds: &hdf5::Dataset, name: &str) -> Result<()> {
    let c = CString::new(name).map_err(|e| h5err(path, "naming a dimension", e))?;
    let _lock = sys::LOCK.lock();
    // SAFETY: `ds` is a live dataset id; the library lock is held.
    let r = unsafe { H5DSset_scale(ds.id(), c.as_ptr()) };
    if r < 0 {
        return Err(h5err(
            path,
            &format!("making {} a dimension scale", ds.name()),
            name,
        ));
    }
    Ok(())
}

pub(super) fn attach(path: &Path, var: &hdf5::Dataset, scales: &[&hdf5::Dataset]) -> Result<()> {
    let _lock = sys::LOCK.lock();
    for (i, s) in scales.iter().enumerate() {
        // SAFETY: live dataset ids; the library lock is held.
        let r = unsafe { H5DSattach_scale(var.id(), s.id(), i as u32) };
        if r < 0 {
            return Err(h5err(
                path,
                &format!("attaching dimension {i} of {}", var.name()),
                s.name(),
            ));
        }
    }
    Ok(())
}

/// The atomic write (a temporary file beside the target, renamed into place) is
/// [`pinna_util::write_atomic`]; its failures are I/O errors on the target.
impl From<pinna_util::AtomicWriteError> for SofaError {
    fn from(e: pinna_util::AtomicWriteError) -> Self {
        SofaError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

pub(crate) fn dataset(
    path: &Path,
    f: &hdf5::Group,
    name: &str,
    shape: &[usize],
    data: &[f64],
) -> Result<hdf5::Dataset> {
    let ds = f
        .new_dataset::<f64>()
        .shape(shape)
        .create(name)
        .map_err(|e| h5err(path, &format!("creating {name}"), e))?;
    ds.write_raw(data)
        .map_err(|e| h5err(path, &format!("writing {name}"), e))?;
    Ok(ds)
}

/// Opens read-only without HDF5's advisory file lock ([`pinna_util::hdf5`] says why),
/// with errors naming the file.
pub(crate) fn open_for_reading(path: &Path) -> Result<hdf5::File> {
    pinna_util::hdf5::open(path).map_err(|e| h5err(path, "opening", e))
}

/// Creates without the advisory lock ([`pinna_util::hdf5`]), with errors naming the
/// file.
pub(crate) fn create_for_writing(path: &Path) -> Result<hdf5::File> {
    pinna_util::hdf5::create(path).map_err(|e| h5err(path, "creating the file", e))
}

/// Dataset `name` as float64 values and its shape. Its declared size (values × 8 bytes)
/// is compared with `budget_bytes` before anything is read: a chunked dataset that was
/// never written can declare terabytes in a file of a kilobyte. The budget comes from
/// the caller (the CLI passes `deform::limits::MemoryBudget`'s; this crate does not
/// depend on deform).
pub(crate) fn read_f64(
    path: &Path,
    f: &hdf5::Group,
    name: &str,
    budget_bytes: u64,
) -> Result<(Vec<f64>, Vec<usize>)> {
    let ds = f.dataset(name).map_err(|_| SofaError::Format {
        path: path.to_path_buf(),
        field: name.into(),
        problem: "missing".into(),
    })?;
    let shape = ds.shape();
    let count = shape
        .iter()
        .fold(1u128, |p, &d| p.saturating_mul(d as u128));
    let bytes = count.saturating_mul(8);
    if bytes > u128::from(budget_bytes) {
        return Err(SofaError::Format {
            path: path.to_path_buf(),
            field: name.into(),
            problem: format!(
                "declares shape {shape:?} ({count} float64 values = {:.3e} bytes), more than the memory budget of {:.3e} bytes (the file is corrupt, or give a smaller input)",
                bytes as f64, budget_bytes as f64
            ),
        });
    }
    let v = ds.read_raw::<f64>().map_err(|e| SofaError::Format {
        path: path.to_path_buf(),
        field: name.into(),
        problem: format!("not readable as float64: {e}"),
    })?;
    Ok((v, shape))
}

pub(crate) fn read_str_attr(loc: &hdf5::Location, name: &str) -> Option<String> {
    let a = loc.attr(name).ok()?;
    if let Ok(s) = a.read_scalar::<hdf5::types::VarLenUnicode>() {
        return Some(s.as_str().to_string());
    }
    if let Ok(s) = a.read_scalar::<hdf5::types::VarLenAscii>() {
        return Some(s.as_str().to_string());
    }
    a.read_scalar::<hdf5::types::FixedAscii<1024>>()
        .ok()
        .map(|s| s.as_str().to_string())
}
