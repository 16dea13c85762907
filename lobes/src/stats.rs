//! Summary statistics over shapes or individuals: count, mean, sample standard deviation
//! (n − 1 in the denominator), median (mean of the two middle values for even n),
//! minimum and maximum; the empirical CDF as steps ([`ecdf`]) and the Bonferroni
//! adjustment of a p-value ([`bonferroni`]).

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

/// Bonferroni-adjusted p-value of one of `tests` tests: min(1, tests · p) (p itself for
/// `tests` ≤ 1).
pub fn bonferroni(p: f64, tests: usize) -> f64 {
    (p * tests.max(1) as f64).min(1.0)
}

/// The right-continuous empirical CDF of `values` as steps: the distinct values in
/// increasing order, each with the share of values ≤ it (the last is 1). Non-finite
/// values are an error; an empty sample gives no steps.
pub fn ecdf(values: &[f64]) -> Result<Vec<(f64, f64)>> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(LobesError::BadSample {
            sample: "ECDF".into(),
            problem: format!("value {i} is {}; expected a finite number", values[i]),
        });
    }
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len() as f64;
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (k, &v) in s.iter().enumerate() {
        let f = (k + 1) as f64 / n;
        match out.last_mut() {
            Some(last) if last.0 == v => last.1 = f,
            _ => out.push((v, f)),
        }
    }
    Ok(out)
}
