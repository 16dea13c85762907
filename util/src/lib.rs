//! Utilities shared by pinna's crates, written once.
//!
//! The crate sits below every other crate of the workspace: `deform` and `acoustics`
//! (which must not depend on each other) both need the same atomic writer and the same
//! lock-free HDF5 open, and the CLI uses them too. It depends on nothing of pinna's.
//!
//! * [`atomic`] — write a file beside its target under a temporary name, then rename it
//!   into place, so that no reader ever sees a half-written file;
//! * [`hdf5`] — open and create HDF5 files without HDF5's advisory file lock;
//! * [`csv`] — header-named CSV tables read into serde rows, errors naming file, line and column;
//! * [`kuhn`] — the six-tetrahedron split of a cube that `deform`'s marching surface and
//!   `acoustics`' cut cells both use;
//! * [`median`] — the median of bench timings.

pub mod atomic;
pub mod csv;
pub mod hdf5;
pub mod kuhn;

pub use atomic::{write_atomic, write_bytes_atomic, AtomicWriteError};

/// The upper median of `v` (`v[n / 2]` after sorting by [`f64::total_cmp`]), as the
/// examples and benches report their timings. Panics on an empty `v`.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[cfg(test)]
mod tests {
    #[test]
    fn median_is_the_upper_middle_value() {
        assert_eq!(super::median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
    }
}
