//! `acoustics`: frequency-domain Helmholtz FEM beampatterns of sound-hard scatterers
//! (DESIGN.md, "Acoustics"). Takes plain arrays; does not depend on `deform`.

pub mod beampattern;
pub mod sofa;

pub use beampattern::Beampattern;
