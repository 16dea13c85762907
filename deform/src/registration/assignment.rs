//! The suggested correspondence after registration: the least-squares one-to-one
//! assignment (Hungarian algorithm) of the smaller point set to the larger.

use super::RigidTransform;
use crate::error::{DeformError, Result};
use nalgebra::Vector3;

/// Optimal assignment for a `rows × cols` cost matrix (row major), `rows ≤ cols`:
/// `result[r]` is the column of row `r`, minimising the total cost (Hungarian algorithm
/// with potentials, O(rows² · cols)).
pub fn hungarian(cost: &[f64], rows: usize, cols: usize) -> Result<Vec<usize>> {
    crate::error::check_len(
        "assignment: cost matrix entries (rows × cols)",
        cost.len(),
        rows * cols,
    )?;
    if rows > cols {
        return Err(DeformError::TooFew {
            what: "assignment: cost matrix columns (at least one per row)",
            found: cols,
            needed: rows,
        });
    }
    if let Some(i) = cost.iter().position(|c| !c.is_finite()) {
        return Err(DeformError::NotFinite {
            what: "assignment: cost entry",
            index: Some(i),
            value: vec![cost[i]],
        });
    }
    // 1-based potentials formulation (rows = "workers", cols = "jobs").
    let inf = f64::INFINITY;
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut p = vec![0usize; cols + 1]; // p[j] = row assigned to column j (1-based)
    let mut way = vec![0usize; cols + 1];
    for i in 1..=rows {
        p[0] = i;
        let mut j0 = 0usize;
        let mut minv = vec![inf; cols + 1];
        let mut used = vec![false; cols + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0usize;
            for j in 1..=cols {
                if !used[j] {
                    let cur = cost[(i0 - 1) * cols + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=cols {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![0usize; rows];
    for j in 1..=cols {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    Ok(out)
}

/// One suggested pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SuggestedMatch {
    /// Index into the source (CT) landmarks.
    pub source: usize,
    /// Index into the target (observed) landmarks.
    pub target: usize,
    /// Distance after registration, metres.
    pub distance_m: f64,
}

/// A correspondence table proposed by optimal assignment: **a suggestion for review**,
/// never an established correspondence.
#[derive(Clone, Debug, PartialEq)]
pub struct SuggestedCorrespondence {
    /// Always `true`: marks the table as a suggestion.
    pub is_suggestion: bool,
    /// One pair per point of the smaller set, ordered by that set's index.
    pub matches: Vec<SuggestedMatch>,
    /// RMS of the pair distances, metres.
    pub rms_m: f64,
}

/// Optimal one-to-one assignment (least total squared distance) between `T(source)`
/// and `target` (see the module doc).
pub fn suggest_correspondence(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    transform: &RigidTransform,
) -> Result<SuggestedCorrespondence> {
    if source.is_empty() || target.is_empty() {
        return Err(DeformError::Empty {
            what: "suggested correspondence: empty point set",
        });
    }
    let st: Vec<[f64; 3]> = source.iter().map(|x| transform.apply(*x)).collect();
    let source_rows = st.len() <= target.len();
    let (rows, cols) = if source_rows {
        (st.len(), target.len())
    } else {
        (target.len(), st.len())
    };
    let mut cost = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let (a, b) = if source_rows {
                (st[r], target[c])
            } else {
                (st[c], target[r])
            };
            let d = (Vector3::from(a) - Vector3::from(b)).norm();
            cost[r * cols + c] = d * d;
        }
    }
    let assign = hungarian(&cost, rows, cols)?;
    let mut ss = 0.0;
    let matches: Vec<SuggestedMatch> = assign
        .iter()
        .enumerate()
        .map(|(r, &c)| {
            let (s, t) = if source_rows { (r, c) } else { (c, r) };
            let d = (Vector3::from(st[s]) - Vector3::from(target[t])).norm();
            ss += d * d;
            SuggestedMatch {
                source: s,
                target: t,
                distance_m: d,
            }
        })
        .collect();
    let rms_m = (ss / matches.len() as f64).sqrt();
    Ok(SuggestedCorrespondence {
        is_suggestion: true,
        matches,
        rms_m,
    })
}
