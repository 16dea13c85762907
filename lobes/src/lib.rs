//! `lobes` crate.
