//! Summary statistics over shapes or individuals: count, mean, sample standard deviation
//! (n − 1 in the denominator), median (mean of the two middle values for even n),
//! minimum and maximum.

use crate::error::{LobesError, Result};
use serde::Serialize;

/// Summary of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (NaN for n = 1).
    pub std_dev: f64,
    /// Median.
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// Summary of `values` (non-empty, finite).
pub fn summary(values: &[f64], name: &str) -> Result<Summary> {
    if values.is_empty() {
        return Err(LobesError::BadSample {
            sample: name.into(),
            problem: "empty; expected at least one value".into(),
        });
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(LobesError::BadSample {
            sample: name.into(),
            problem: format!("value {i} is {}; expected a finite number", values[i]),
        });
    }
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        f64::NAN
    };
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    Ok(Summary {
        n,
        mean,
        std_dev: var.sqrt(),
        median,
        min: s[0],
        max: s[n - 1],
    })
}
