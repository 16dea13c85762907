//! Opening and creating HDF5 files without HDF5's advisory file lock: the one
//! implementation is [`pinna_util::hdf5`] (shared with `acoustics`, which cannot depend
//! on this crate), where the reason is given. Every HDF5 file pinna's crates open goes
//! through these two functions.

pub use pinna_util::hdf5::{create, open};
