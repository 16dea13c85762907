//! Helpers shared by the `deform` integration tests (each test file is its own crate and
//! uses only some of them).
#![allow(dead_code)]

#[path = "../../../tests/support/python_peer.rs"]
mod python_peer;
// Each test crate uses only some of them.
#[allow(unused_imports)]
pub use python_peer::{ci, python_has, require_python};
