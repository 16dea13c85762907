//! `validation` crate.
