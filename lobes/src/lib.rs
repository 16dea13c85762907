//! `lobes`: mainlobes and sidelobes of beampatterns on the sphere, their total
//! sensitivities and beam overlaps, and the two-sample Kolmogorov–Smirnov test
//! (thesis chapter 6.1; DESIGN.md, "Spherical maps").
//!
//! * [`grid`]: directions (SOFA convention), the [`SphericalGrid`] trait with exact cell
//!   solid angles and adjacency, the azimuth/elevation grid; [`healpix`]: HEALPix.
//! * [`resample`]: a field from one grid to another.
//! * [`region`]: cell sets, connected components, overlap |A∩B|/|A∪B|.
//! * [`lobe`]: mainlobe / sidelobe region / dominant sidelobe, total sensitivity
//!   (eq. 6.1), strong-sidelobe test, adjacent-frequency overlaps.
//! * [`ks`]: two-sample KS test as scipy computes it; [`sample`]: which shapes enter it
//!   (thesis 6.1: the strong-sidelobe shapes), and each group of shapes (an individual)
//!   against the rest ([`sample::against_rest`]); [`stats`]: summaries, ECDF steps,
//!   the Bonferroni adjustment.
//!
//! Gains are linear amplitudes (dB = 20 log₁₀; the total sensitivity may integrate their
//! square, [`lobe::Directivity`]); the crate takes plain arrays and does not
//! depend on `acoustics` or `deform`. Libraries never print.

pub mod error;
pub mod grid;
pub mod healpix;
pub mod ks;
pub mod lobe;
pub mod region;
pub mod resample;
pub mod sample;
pub mod stats;

pub use error::{LobesError, Result};
pub use grid::{AzElGrid, Direction, Grid, SphericalGrid};
pub use healpix::HealpixGrid;
pub use ks::{ks_2samp, KsMethod, KsResult};
pub use lobe::{analyse, find_lobes, Directivity, LobeAnalysis, LobeParams};
pub use region::{connected_components, overlap, Region};
pub use resample::resample;
pub use sample::{against_rest, GroupVsRest, KsOutcome, KsSamples, KsSelection, ShapeOverlaps};
