//! `validation` crate.

pub mod analytic;
