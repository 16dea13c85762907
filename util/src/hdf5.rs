//! Opening and creating HDF5 files without HDF5's advisory file lock.
//!
//! HDF5 (1.10.7 and later) takes an `flock` on every file it opens, and it opens files
//! without `O_CLOEXEC`. A child process started anywhere in the program while a file is
//! open (a browser rendering a figure, python in a test, another `pinna`) inherits the
//! descriptor and with it the lock, and keeps it for as long as it runs; a later open of
//! that file in this process then fails with "unable to lock file, errno = 11". pinna
//! writes every file to a temporary name and renames it into place ([`crate::atomic`]),
//! so no reader ever sees a half-written file and the lock protects nothing here. Every
//! HDF5 file pinna's crates open goes through these two functions.

use std::path::Path;

/// Opens `path` read-only, without the advisory lock.
pub fn open(path: &Path) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
}

/// Creates (truncating) `path` for writing, without the advisory lock.
pub fn create(path: &Path) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .create(path)
}
