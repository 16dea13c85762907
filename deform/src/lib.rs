//! `deform`: from a labelled CT volume and sparse landmark displacements to complete,
//! elastically fitted ear shapes (thesis chapters 3–4, appendix A).
//!
//! Units are SI throughout (metres). See `../shared/DESIGN.md` for the data flow.

pub mod error;
pub mod mesh;
pub mod registration;
pub mod smallmat;
pub mod stereo;
pub mod volume;

pub use error::{DeformError, Result};
pub use mesh::HexMesh;
pub use volume::Volume;
