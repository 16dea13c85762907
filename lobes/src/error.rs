//! Errors of the `lobes` crate. Every variant carries the offending value and says what
//! was expected, so the CLI can report it without further context.

use thiserror::Error;

/// Everything that can go wrong in `lobes`.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LobesError {
    /// A gain is NaN, infinite or negative.
    #[error("gain at frequency index {frequency}, direction index {direction} is {value}; expected a finite value >= 0")]
    InvalidGain {
        frequency: usize,
        direction: usize,
        value: f64,
    },
    /// All gains of one frequency are zero: there is no maximum to normalise to.
    #[error("all gains at frequency index {frequency} are zero; expected a positive maximum")]
    ZeroPattern { frequency: usize },
    /// The data length does not match the grid.
    #[error("{what}: grid has {expected} directions but the data has {got} values")]
    GridMismatch {
        what: String,
        expected: usize,
        got: usize,
    },
    /// A region that a measure needs is empty (e.g. overlap of two empty regions).
    #[error("region '{what}' is empty; expected at least one cell")]
    EmptyRegion { what: String },
    /// Fewer frequencies than a measure needs.
    #[error("{what} needs at least {needed} frequencies, got {got}")]
    TooFewFrequencies {
        what: String,
        needed: usize,
        got: usize,
    },
    /// A grid parameter is out of range.
    #[error("invalid grid: {0}")]
    InvalidGrid(String),
    /// A parameter is out of range.
    #[error("invalid parameter {name} = {value}; expected {expected}")]
    InvalidParameter {
        name: String,
        value: f64,
        expected: String,
    },
    /// A named setting has a value outside its list of choices.
    #[error("invalid {name} \"{value}\"; expected {expected}")]
    InvalidChoice {
        name: String,
        value: String,
        expected: String,
    },
    /// Directions that match no supported grid.
    #[error("directions do not form a supported grid: {0}")]
    UnrecognisedDirections(String),
    /// A statistical sample is empty or holds a non-finite value.
    #[error("sample {sample}: {problem}")]
    BadSample { sample: String, problem: String },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, LobesError>;
