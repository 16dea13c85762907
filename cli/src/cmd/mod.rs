//! One module per subcommand.

pub mod fit_truth;
pub mod inspect;
pub mod lobes;
pub mod phantom;
pub mod stats;
