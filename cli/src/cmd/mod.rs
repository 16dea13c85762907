//! One module per subcommand.

pub mod inspect;
pub mod lobes;
pub mod phantom;
pub mod stats;
