//! `deform`: from a labelled CT volume and sparse landmark displacements to complete,
//! elastically fitted ear shapes (thesis chapters 3–4, appendix A).
//!
//! Units are SI throughout (metres). The workspace README ("What is where", "The demo")
//! gives the data flow.

pub mod dense;
pub mod elasticity;
pub mod error;
pub mod fit;
pub mod hdf5_file;
pub mod landmark_selection;
pub mod landmarks;
pub mod limits;
pub mod mesh;
pub mod mesh_boundary;
pub mod mesh_io;
pub mod quality;
pub mod registration;
pub mod stereo;
pub mod surface;
pub mod theta_selection;
pub mod volume;
pub mod volume_io;

pub use error::{DeformError, Result};
pub use mesh::HexMesh;
pub use volume::Volume;
