//! `acoustics` crate.
