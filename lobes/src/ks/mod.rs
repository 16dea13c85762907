//! Two-sample Kolmogorov–Smirnov test (two-sided), p-values as scipy 1.17
//! `scipy.stats.ks_2samp(a, b, alternative="two-sided", method=…)` computes them.
//!
//! Statistic: D = max_x |F_a(x) − F_b(x)| over the pooled sample, with right-continuous
//! empirical CDFs (ties handled by counting values ≤ x).
//!
//! * **exact**: with g = gcd(n, m), L = n·m/g and h = round(D·L), D is snapped to h/L and
//!   p = P(D_{n,m} ≥ h/L) is the share of lattice paths from (0,0) to (n,m) that leave the
//!   band |x/n − y/m| < h/L: for n = m by the alternating binomial sum in Horner form,
//!   otherwise by Hodges' inside method in the numerically stable 1 − p form of Viehmann
//!   (arXiv 2102.08037).
//! * **asymp**: with eₙ = round_half_even(n·m/(n+m)), p = P(Dₑ ≥ D) for the one-sample
//!   two-sided Kolmogorov distribution of size eₙ (scipy's `kstwo.sf`), computed as in
//!   Simard & L'Ecuyer (2011): Ruben–Gambino closed forms for nD ≤ 1 and nD ≥ n−1,
//!   2·Smirnov(n, D) (Birnbaum–Tingey sum, exact) when it is exact or accurate enough,
//!   the Durbin matrix (Marsaglia–Tsang–Wang) or Pomeranz recursion for small n·D², the
//!   Pelz–Good expansion for large n.
//! * **auto**: exact when max(n, m) ≤ 10 000, otherwise asymp; exact also falls back to
//!   asymp when lcm(n, m) is too large or the exact value is not a probability.
//!
//! The distributions, one module each: the exact two-sample one (`exact`), the
//! one-sample two-sided Kolmogorov one (`kolmogorov`) and the one-sided Smirnov one
//! (`smirnov`).

mod exact;
mod kolmogorov;
mod smirnov;

use crate::error::{LobesError, Result};
use exact::{outer_prob_inside_method, prob_outside_square};
use serde::Serialize;

pub use kolmogorov::kolmogn_sf;
pub use smirnov::smirnov_sf;

/// How the p-value is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum KsMethod {
    /// Exact distribution of the two-sample statistic.
    Exact,
    /// One-sample Kolmogorov distribution at the effective size.
    Asymp,
    /// Exact if both samples have ≤ 10 000 values, else asymp.
    Auto,
}

impl KsMethod {
    /// Name as scipy spells it.
    pub fn name(self) -> &'static str {
        match self {
            KsMethod::Exact => "exact",
            KsMethod::Asymp => "asymp",
            KsMethod::Auto => "auto",
        }
    }
}

impl std::str::FromStr for KsMethod {
    type Err = LobesError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "exact" => Ok(KsMethod::Exact),
            "asymp" => Ok(KsMethod::Asymp),
            "auto" => Ok(KsMethod::Auto),
            _ => Err(LobesError::InvalidParameter {
                name: format!("KS method '{s}'"),
                value: f64::NAN,
                expected: "exact, asymp or auto".into(),
            }),
        }
    }
}

/// Result of [`ks_2samp`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct KsResult {
    /// D.
    pub statistic: f64,
    /// Two-sided p-value.
    pub pvalue: f64,
    /// The method actually used (never `Auto`).
    pub method: KsMethod,
}

const MAX_AUTO_N: usize = 10_000;

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        let t = a % b;
        a = b;
        b = t;
    }
    a
}

/// Two-sided two-sample KS test of samples `a` and `b` (see the module doc).
pub fn ks_2samp(a: &[f64], b: &[f64], method: KsMethod) -> Result<KsResult> {
    for (name, s) in [("a", a), ("b", b)] {
        if s.is_empty() {
            return Err(LobesError::BadSample {
                sample: name.into(),
                problem: "empty; expected at least one value".into(),
            });
        }
        if let Some(i) = s.iter().position(|v| !v.is_finite()) {
            return Err(LobesError::BadSample {
                sample: name.into(),
                problem: format!("value {i} is {}; expected a finite number", s[i]),
            });
        }
    }
    let mut x = a.to_vec();
    let mut y = b.to_vec();
    x.sort_by(f64::total_cmp);
    y.sort_by(f64::total_cmp);
    let (n1, n2) = (x.len(), y.len());
    // cdf1 − cdf2 at every pooled value (counts of values ≤ v), as scipy.
    let count_le = |s: &[f64], v: f64| s.partition_point(|&t| t <= v);
    let mut max_s = f64::NEG_INFINITY;
    let mut min_s = f64::INFINITY;
    for &v in x.iter().chain(y.iter()) {
        let d = count_le(&x, v) as f64 / n1 as f64 - count_le(&y, v) as f64 / n2 as f64;
        max_s = max_s.max(d);
        min_s = min_s.min(d);
    }
    let min_s = (-min_s).clamp(0.0, 1.0);
    let mut d = if min_s > max_s { min_s } else { max_s };

    let g = gcd(n1 as u64, n2 as u64);
    let (n1g, n2g) = (n1 as u64 / g, n2 as u64 / g);
    let mut mode = match method {
        KsMethod::Auto => {
            if n1.max(n2) <= MAX_AUTO_N {
                KsMethod::Exact
            } else {
                KsMethod::Asymp
            }
        }
        KsMethod::Exact if n1g as f64 >= i32::MAX as f64 / n2g as f64 => KsMethod::Asymp,
        m => m,
    };
    let mut prob = f64::NAN;
    if mode == KsMethod::Exact {
        let lcm = n1g * n2 as u64;
        let h = (d * lcm as f64).round_ties_even() as u64;
        d = h as f64 / lcm as f64;
        let p = if h == 0 {
            1.0
        } else if n1 == n2 {
            prob_outside_square(n1 as u64, h)
        } else {
            outer_prob_inside_method(n1 as u64, n2 as u64, g, h)
        };
        if p.is_finite() && (0.0..=1.0).contains(&p) {
            prob = p;
        } else {
            mode = KsMethod::Asymp;
        }
    }
    if mode == KsMethod::Asymp {
        let (m, n) = if n1 >= n2 {
            (n1 as f64, n2 as f64)
        } else {
            (n2 as f64, n1 as f64)
        };
        let en = (m * n / (m + n)).round_ties_even();
        prob = kolmogn_sf(en as u64, d);
    }
    Ok(KsResult {
        statistic: d,
        pvalue: prob.clamp(0.0, 1.0),
        method: mode,
    })
}
