//! Landmarks from CT labels (thesis 3.1.1): each dot of contrast agent is one
//! 26-connected component of [`LANDMARK`] voxels.
//!
//! For each component: its centroid (mean of voxel centres), and the hex element that
//! carries it in the elastic model — the element of the solid voxel containing the
//! centroid. A dot painted on a curved surface can have its centroid in air (a crescent
//! of voxels); then the *nearest* solid voxel to the centroid is used (Euclidean
//! distance between voxel centres, ties to the lower voxel index), and
//! [`CtLandmark::centroid_in_air`] records that this happened.
//!
//! Ids are assigned in scan order: component `id` is the one whose lowest voxel index
//! is the `id`-th smallest (deterministic, independent of threads).

use crate::error::{DeformError, Result};
use crate::volume::{Volume, LANDMARK};

/// One landmark found in the CT volume.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CtLandmark {
    /// Id (scan order of components).
    pub id: usize,
    /// Number of landmark voxels in the component.
    pub voxel_count: usize,
    /// Centroid of the component's voxel centres, metres.
    pub centroid_m: [f64; 3],
    /// Linear index of the solid voxel that carries the landmark.
    pub voxel: usize,
    /// Index of that voxel's element in the mesh built by `HexMesh::from_volume`
    /// (elements are the solid voxels in increasing linear index).
    pub element: usize,
    /// Position of the carrying element's centre, metres.
    pub element_centre_m: [f64; 3],
    /// True when the centroid fell in air and the nearest solid voxel was taken.
    pub centroid_in_air: bool,
    /// Elements of all the dot's voxels, increasing (its footprint,
    /// `LandmarkSelection::from_element_sets`). Not serialised.
    #[serde(skip)]
    pub dot_elements: Vec<usize>,
}

/// The 26-connected components of landmark voxels, with centroids and elements.
pub fn extract_landmarks(volume: &Volume) -> Result<Vec<CtLandmark>> {
    let mut component = vec![u32::MAX; volume.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    // Element index of each solid voxel: its rank among solid voxels.
    let mut element_of = vec![usize::MAX; volume.len()];
    let mut rank = 0;
    for (v, &l) in volume.labels.iter().enumerate() {
        if Volume::is_solid_label(l) {
            element_of[v] = rank;
            rank += 1;
        }
    }
    for start in 0..volume.len() {
        if volume.labels[start] != LANDMARK || component[start] != u32::MAX {
            continue;
        }
        let id = out.len();
        component[start] = id as u32;
        stack.push(start);
        let mut sum = [0.0f64; 3];
        let mut count = 0usize;
        let mut dot_elements = Vec::new();
        let mut bbox = ([usize::MAX; 3], [0usize; 3]);
        while let Some(v) = stack.pop() {
            let ijk = volume.ijk(v);
            let c = volume.voxel_centre(ijk);
            for d in 0..3 {
                sum[d] += c[d];
                bbox.0[d] = bbox.0[d].min(ijk[d]);
                bbox.1[d] = bbox.1[d].max(ijk[d]);
            }
            count += 1;
            dot_elements.push(element_of[v]);
            for w in volume.neighbours26(v) {
                if volume.labels[w] == LANDMARK && component[w] == u32::MAX {
                    component[w] = id as u32;
                    stack.push(w);
                }
            }
        }
        let centroid = sum.map(|s| s / count as f64);
        let (voxel, in_air) = carrying_voxel(volume, centroid, bbox).ok_or_else(|| {
            DeformError::within(
                format!("landmark {id}"),
                DeformError::NoSolution {
                    what: "no solid voxel found near the centroid",
                    searched: vec![
                        ("centroid x (m)", centroid[0]),
                        ("centroid y (m)", centroid[1]),
                        ("centroid z (m)", centroid[2]),
                    ],
                },
            )
        })?;
        out.push(CtLandmark {
            id,
            voxel_count: count,
            centroid_m: centroid,
            voxel,
            element: element_of[voxel],
            element_centre_m: volume.voxel_centre(volume.ijk(voxel)),
            centroid_in_air: in_air,
            dot_elements: {
                dot_elements.sort_unstable();
                dot_elements
            },
        });
    }
    Ok(out)
}

/// The solid voxel containing `p`, or else the nearest solid voxel searched in growing
/// shells around `p` (the component's own voxels are solid, so a search over its bounding
/// box plus one voxel always succeeds).
fn carrying_voxel(
    volume: &Volume,
    p: [f64; 3],
    bbox: ([usize; 3], [usize; 3]),
) -> Option<(usize, bool)> {
    let h = volume.voxel_size_m;
    let cell: Vec<i64> = (0..3)
        .map(|d| ((p[d] - volume.origin_m[d]) / h).floor() as i64)
        .collect();
    let inside = (0..3).all(|d| cell[d] >= 0 && (cell[d] as usize) < volume.dims[d]);
    if inside {
        let v = volume.index(cell[0] as usize, cell[1] as usize, cell[2] as usize);
        if Volume::is_solid_label(volume.labels[v]) {
            return Some((v, false));
        }
    }
    let mut best: Option<(f64, usize)> = None;
    for k in bbox.0[2].saturating_sub(1)..=(bbox.1[2] + 1).min(volume.dims[2] - 1) {
        for j in bbox.0[1].saturating_sub(1)..=(bbox.1[1] + 1).min(volume.dims[1] - 1) {
            for i in bbox.0[0].saturating_sub(1)..=(bbox.1[0] + 1).min(volume.dims[0] - 1) {
                let v = volume.index(i, j, k);
                if !Volume::is_solid_label(volume.labels[v]) {
                    continue;
                }
                let c = volume.voxel_centre([i, j, k]);
                let d2: f64 = (0..3).map(|d| (c[d] - p[d]).powi(2)).sum();
                if best.is_none_or(|(b, bv)| d2 < b || (d2 == b && v < bv)) {
                    best = Some((d2, v));
                }
            }
        }
    }
    best.map(|(_, v)| (v, true))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::TISSUE;

    #[test]
    fn diagonal_voxels_are_one_component_and_separate_dots_two() {
        let mut v = Volume::new([6, 6, 6], 1.0, [0.0; 3]).unwrap();
        v.labels.iter_mut().for_each(|l| *l = TISSUE);
        let a = v.index(1, 1, 1);
        let b = v.index(2, 2, 2); // touches `a` only at a corner: 26-connected
        let c = v.index(5, 5, 5);
        v.labels[a] = LANDMARK;
        v.labels[b] = LANDMARK;
        v.labels[c] = LANDMARK;
        let lm = extract_landmarks(&v).unwrap();
        assert_eq!(lm.len(), 2);
        assert_eq!(lm[0].voxel_count, 2);
        assert_eq!(lm[0].dot_elements, vec![a, b]); // all voxels solid: element = voxel
        assert_eq!(lm[0].centroid_m, [2.0, 2.0, 2.0]); // mean of centres 1.5 and 2.5
        assert!(!lm[0].centroid_in_air);
        assert_eq!(lm[1].centroid_m, [5.5, 5.5, 5.5]);
        assert_eq!(lm[1].element, v.index(5, 5, 5)); // all voxels solid: element = voxel
    }

    #[test]
    fn crescent_with_centroid_in_air_takes_nearest_solid_voxel() {
        // An L of landmark voxels whose centroid lies in an air voxel.
        let mut v = Volume::new([3, 3, 1], 1.0, [0.0; 3]).unwrap();
        for (i, j) in [(0, 0), (1, 0), (2, 0), (0, 1), (0, 2)] {
            let idx = v.index(i, j, 0);
            v.labels[idx] = LANDMARK;
        }
        let lm = extract_landmarks(&v).unwrap();
        assert_eq!(lm.len(), 1);
        // centroid = (0.5+1.5+2.5+0.5+0.5)/5 = 1.1 in x and y → voxel (1,1) is air.
        assert!(lm[0].centroid_in_air);
        let [i, j, _] = v.ijk(lm[0].voxel);
        assert!((i, j) == (1, 0) || (i, j) == (0, 1));
    }
}
