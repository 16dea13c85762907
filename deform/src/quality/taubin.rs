//! Taubin λ|μ smoothing of a surface's vertex positions (Taubin 1995), the curvature
//! measure's optional pre-smoothing (module doc of [`super`]).

use rayon::prelude::*;

/// Taubin λ|μ smoothing of the vertex positions (Taubin 1995): `2·iterations` umbrella
/// steps `p ← p + f (mean(neighbours) − p)`, alternately `f = λ > 0` (shrinking) and
/// `f = μ < −λ` (inflating). Each step is `I + f L` with the fixed umbrella operator
/// `L` (uniform weights 1/degree, from the connectivity only), so the whole filter is
/// one fixed linear operator of the positions: the same for every deformed shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taubin {
    /// Number of λ|μ pairs (0: no smoothing).
    pub iterations: usize,
    /// Shrinking factor, `0 < λ < 1`.
    pub lambda: f64,
    /// Inflating factor, `μ < −λ`.
    pub mu: f64,
}

impl Taubin {
    /// No smoothing.
    pub const NONE: Taubin = Taubin {
        iterations: 0,
        lambda: 0.5,
        mu: -0.53,
    };
}

/// Applies the Taubin filter `t` with umbrella neighbours `adj` to `positions`.
pub fn taubin_apply(adj: &[Vec<usize>], positions: &[[f64; 3]], t: Taubin) -> Vec<[f64; 3]> {
    let mut cur = positions.to_vec();
    let mut next = cur.clone();
    for it in 0..2 * t.iterations {
        let f = if it % 2 == 0 { t.lambda } else { t.mu };
        next.par_iter_mut().enumerate().for_each(|(v, out)| {
            let p = cur[v];
            let nb = &adj[v];
            if nb.is_empty() {
                *out = p;
                return;
            }
            let mut m = [0.0; 3];
            for &j in nb {
                for d in 0..3 {
                    m[d] += cur[j][d];
                }
            }
            let inv = 1.0 / nb.len() as f64;
            *out = std::array::from_fn(|d| p[d] + f * (m[d] * inv - p[d]));
        });
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}
