//! Regions on the sphere: sets of grid cells, their connected components, solid angles
//! and overlaps.
//!
//! A region R is a set of cells; its solid angle is |R| = Σ_{i∈R} ΔΩᵢ. Connected components
//! use the grid's 8-adjacency (which wraps at azimuth ±180° and closes over the poles), by
//! breadth-first search. Overlap of two regions (thesis 6.1) is the Jaccard ratio in solid
//! angle, |A ∩ B| / |A ∪ B|.

use crate::error::{LobesError, Result};
use crate::grid::SphericalGrid;
use std::collections::VecDeque;

/// A set of cells of one grid, as sorted cell indices.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Region {
    cells: Vec<usize>,
}

impl Region {
    /// From cell indices in any order (duplicates removed).
    pub fn from_cells(mut cells: Vec<usize>) -> Self {
        cells.sort_unstable();
        cells.dedup();
        Self { cells }
    }

    /// From a mask.
    pub fn from_mask(mask: &[bool]) -> Self {
        Self {
            cells: mask
                .iter()
                .enumerate()
                .filter_map(|(i, &m)| m.then_some(i))
                .collect(),
        }
    }

    /// Sorted cell indices.
    pub fn cells(&self) -> &[usize] {
        &self.cells
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True when no cell belongs to the region.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Whether cell `i` belongs to the region.
    pub fn contains(&self, i: usize) -> bool {
        self.cells.binary_search(&i).is_ok()
    }

    /// Solid angle Σ ΔΩᵢ, steradians.
    pub fn solid_angle(&self, solid_angles: &[f64]) -> f64 {
        self.cells.iter().map(|&i| solid_angles[i]).sum()
    }

    /// Solid angles of the intersection and of the union with `other`.
    pub fn intersection_union(&self, other: &Region, solid_angles: &[f64]) -> (f64, f64) {
        let (a, b) = (&self.cells, &other.cells);
        let (mut i, mut j) = (0, 0);
        let (mut inter, mut union) = (0.0, 0.0);
        while i < a.len() || j < b.len() {
            if j == b.len() || (i < a.len() && a[i] < b[j]) {
                union += solid_angles[a[i]];
                i += 1;
            } else if i == a.len() || b[j] < a[i] {
                union += solid_angles[b[j]];
                j += 1;
            } else {
                inter += solid_angles[a[i]];
                union += solid_angles[a[i]];
                i += 1;
                j += 1;
            }
        }
        (inter, union)
    }
}

/// Beam overlap |A ∩ B| / |A ∪ B| in solid angle (thesis 6.1). Both regions must be of
/// the same grid; an empty union is an error (the ratio is undefined).
pub fn overlap(a: &Region, b: &Region, solid_angles: &[f64]) -> Result<f64> {
    if a.is_empty() && b.is_empty() {
        return Err(LobesError::EmptyRegion {
            what: "union of the two regions whose overlap is asked".into(),
        });
    }
    let (i, u) = a.intersection_union(b, solid_angles);
    Ok(i / u)
}

/// Connected components of the cells where `mask` is true, each as a [`Region`], in the
/// order of their smallest cell index.
pub fn connected_components(grid: &dyn SphericalGrid, mask: &[bool]) -> Result<Vec<Region>> {
    check_len(grid, mask.len(), "mask")?;
    let mut label = vec![u32::MAX; mask.len()];
    let mut out = Vec::new();
    let mut queue = VecDeque::new();
    let mut nb = Vec::with_capacity(8);
    for seed in 0..mask.len() {
        if !mask[seed] || label[seed] != u32::MAX {
            continue;
        }
        let id = out.len() as u32;
        out.push(flood(grid, mask, seed, id, &mut label, &mut queue, &mut nb));
    }
    Ok(out)
}

/// The connected component of `mask` that contains `seed` (empty if `mask[seed]` is
/// false).
pub fn component_containing(
    grid: &dyn SphericalGrid,
    mask: &[bool],
    seed: usize,
) -> Result<Region> {
    check_len(grid, mask.len(), "mask")?;
    if seed >= mask.len() {
        return Err(LobesError::InvalidParameter {
            name: "seed cell".into(),
            value: seed as f64,
            expected: format!("an index below {}", mask.len()),
        });
    }
    if !mask[seed] {
        return Ok(Region::default());
    }
    let mut label = vec![u32::MAX; mask.len()];
    Ok(flood(
        grid,
        mask,
        seed,
        0,
        &mut label,
        &mut VecDeque::new(),
        &mut Vec::with_capacity(8),
    ))
}

fn flood(
    grid: &dyn SphericalGrid,
    mask: &[bool],
    seed: usize,
    id: u32,
    label: &mut [u32],
    queue: &mut VecDeque<usize>,
    nb: &mut Vec<usize>,
) -> Region {
    let mut cells = vec![seed];
    label[seed] = id;
    queue.clear();
    queue.push_back(seed);
    while let Some(i) = queue.pop_front() {
        grid.neighbours(i, nb);
        for &j in nb.iter() {
            if mask[j] && label[j] == u32::MAX {
                label[j] = id;
                cells.push(j);
                queue.push_back(j);
            }
        }
    }
    Region::from_cells(cells)
}

pub(crate) fn check_len(grid: &dyn SphericalGrid, got: usize, what: &str) -> Result<()> {
    if got != grid.len() {
        return Err(LobesError::GridMismatch {
            what: what.into(),
            expected: grid.len(),
            got,
        });
    }
    Ok(())
}
