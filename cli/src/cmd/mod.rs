//! One module per subcommand.

pub mod batch;
pub mod beampattern;
pub mod cycle;
pub mod demo;
pub mod farfield;
pub mod figure;
pub mod fit;
pub mod fit_truth;
pub mod inspect;
pub mod lobes;
pub mod phantom;
pub mod stats;
pub mod stereo;
pub mod validate;
