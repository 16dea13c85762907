//! The cut-cell Helmholtz system: assembly, its application, and the two-level
//! preconditioner that puts the node copies on top of the lattice multigrid.
//!
//! The concepts, one module each: the assembly of the system (`assembly`), the system
//! and its application (`system`) and the preconditioner (`preconditioner`).

mod assembly;
mod preconditioner;
mod system;

pub use assembly::{assemble, expand, Triplets};
pub use preconditioner::CutPreconditioner;
pub use system::{CutSystem, SparseRows};
