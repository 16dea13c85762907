//! Scoring a fit against ground truth (a phantom's true node positions): the RMS and
//! maximum over the mesh nodes of the distance between the fitted and the true
//! position, `|X + U − x_true| = |U − U_true|` with `U_true = x_true − X`.
//!
//! One scoring serves `pinna fit` (the chosen θ, and every θ of the sweep through
//! [`crate::fit::ReferenceDistance`]) and `pinna fit-truth` ([`TrueLandmarkFit`], the
//! fit from the true landmark displacements, without stereo noise: S = I, the element
//! footprint of eq. 3.17, the default material).

use crate::elasticity::{assemble_stiffness, Material};
use crate::fit::{LandmarkSpace, LandmarkSpaceParams, SweepWeights, Workspace};
use crate::landmark_selection::{LandmarkSelection, Weights};
use crate::mesh::HexMesh;
use crate::registration::RigidTransform;
use crate::Result;

/// RMS and maximum over nodes of |u − t| (both 3n).
pub fn rms_and_max(u: &[f64], t: &[f64]) -> (f64, f64) {
    let (mut sq, mut mx) = (0.0f64, 0.0f64);
    for (a, b) in u.chunks(3).zip(t.chunks(3)) {
        let d2: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum();
        sq += d2;
        mx = mx.max(d2.sqrt());
    }
    ((sq / (u.len() / 3).max(1) as f64).sqrt(), mx)
}

/// `U_true = x_true − X` (3n) from the true node positions and the mesh nodes.
pub fn displacement_from_nodes(true_nodes: &[[f64; 3]], nodes: &[[f64; 3]]) -> Result<Vec<f64>> {
    crate::error::check_len(
        "true node positions: nodes (one per mesh node)",
        true_nodes.len(),
        nodes.len(),
    )?;
    Ok(true_nodes
        .iter()
        .zip(nodes)
        .flat_map(|(t, x)| [t[0] - x[0], t[1] - x[1], t[2] - x[2]])
        .collect())
}

/// The true displacement in the moving frame of a rigid motion Q = (R, t):
/// `Rᵀ(x_true − t) − X`, at the same distance from X + U as x_true from Q(X + U).
pub fn in_moving_frame(truth: &[f64], nodes: &[[f64; 3]], motion: &RigidTransform) -> Vec<f64> {
    let mut out = vec![0.0; truth.len()];
    for ((o, u), x) in out
        .chunks_exact_mut(3)
        .zip(truth.chunks_exact(3))
        .zip(nodes)
    {
        let back = motion.apply_inverse([x[0] + u[0], x[1] + u[1], x[2] + u[2]]);
        o.copy_from_slice(&std::array::from_fn::<f64, 3, _>(|d| back[d] - x[d]));
    }
    out
}

/// The fit at one θ scored against the truth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TruthScore {
    pub theta: f64,
    /// RMS landmark residual of the fit, m.
    pub rms_landmarks_m: f64,
    /// RMS and maximum over nodes of the distance to the true position, m.
    pub truth_rms_m: f64,
    pub truth_max_m: f64,
}

/// The fit of the landmark displacements `d` at each θ of `thetas` (weights `sweep`),
/// scored against the true displacement `truth` (3n). `u` is scratch (3n).
pub fn score_thetas(
    space: &LandmarkSpace,
    sweep: &SweepWeights,
    d: &[f64],
    thetas: &[f64],
    truth: &[f64],
    ws: &mut Workspace,
    u: &mut Vec<f64>,
) -> Result<Vec<TruthScore>> {
    u.resize(truth.len(), 0.0);
    thetas
        .iter()
        .map(|&theta| {
            let ev = space.evaluate_sweep(theta, sweep, d, ws)?;
            space.displacement(&ws.g, u);
            let (truth_rms_m, truth_max_m) = rms_and_max(u, truth);
            Ok(TruthScore {
                theta,
                rms_landmarks_m: ev.rms_landmarks_m,
                truth_rms_m,
                truth_max_m,
            })
        })
        .collect()
}

/// The fit of ground-truth instants from their true landmark displacements (S = I),
/// scored against the true node positions (module doc).
pub struct TrueLandmarkFit {
    space: LandmarkSpace,
    sweep: SweepWeights,
    /// CT positions of the landmarks, metres.
    ct: Vec<[f64; 3]>,
    /// Seconds of the stiffness and landmark-space build (a timing, not a result).
    pub build_seconds: f64,
}

impl TrueLandmarkFit {
    /// The landmark space of the landmarks carried by `elements` (one per landmark), at
    /// CT positions `ct`.
    pub fn new(mesh: &HexMesh, elements: &[usize], ct: Vec<[f64; 3]>) -> Result<Self> {
        crate::error::check_len(
            "landmark space: CT positions (one per landmark element)",
            ct.len(),
            elements.len(),
        )?;
        let t0 = std::time::Instant::now();
        let k = assemble_stiffness(mesh, Material::default())?;
        let selection = LandmarkSelection::from_elements(mesh, elements)?;
        let space = LandmarkSpace::build(mesh, &k, &selection, LandmarkSpaceParams::default())?;
        let sweep = space.prepare_weights(&Weights::Identity)?;
        Ok(Self {
            space,
            sweep,
            ct,
            build_seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// `Θ / θ` of eq. 3.26 for this landmark set.
    pub fn theta_scale(&self) -> f64 {
        self.space.theta_scale()
    }

    /// One instant: its true landmark positions (one per landmark) and true node
    /// positions (one per mesh node), fitted and scored at each θ of `thetas`.
    pub fn score(
        &self,
        mesh: &HexMesh,
        true_landmarks: &[[f64; 3]],
        true_nodes: &[[f64; 3]],
        thetas: &[f64],
        ws: &mut Workspace,
        u: &mut Vec<f64>,
    ) -> Result<Vec<TruthScore>> {
        crate::error::check_len(
            "true landmark positions: landmarks (one per landmark of the fit)",
            true_landmarks.len(),
            self.ct.len(),
        )?;
        let d: Vec<f64> = true_landmarks
            .iter()
            .zip(&self.ct)
            .flat_map(|(t, x)| [t[0] - x[0], t[1] - x[1], t[2] - x[2]])
            .collect();
        let truth = displacement_from_nodes(true_nodes, &mesh.nodes)?;
        score_thetas(&self.space, &self.sweep, &d, thetas, &truth, ws, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn rms_and_max_are_over_node_distances() {
        let u = [0.0, 0.0, 0.0, 3.0, 4.0, 0.0];
        let t = [0.0; 6];
        let (rms, max) = rms_and_max(&u, &t);
        assert!((max - 5.0).abs() < 1e-15);
        assert!((rms - (25.0f64 / 2.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn the_moving_frame_keeps_the_distance() {
        let nodes = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]];
        let truth = [0.1, 0.0, 0.0, 0.0, 0.0, 0.2];
        // 90° about z, shifted.
        let q = RigidTransform {
            rotation: Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            translation: Vector3::new(0.5, 0.0, 0.0),
            scale: 1.0,
        };
        let m = in_moving_frame(&truth, &nodes, &q);
        // Q(X + m) is the true position.
        for (k, x) in nodes.iter().enumerate() {
            let back = q.apply([x[0] + m[3 * k], x[1] + m[3 * k + 1], x[2] + m[3 * k + 2]]);
            let want =
                Vector3::from(*x) + Vector3::new(truth[3 * k], truth[3 * k + 1], truth[3 * k + 2]);
            assert!((Vector3::from(back) - want).norm() < 1e-12);
        }
        assert!(displacement_from_nodes(&[[0.0; 3]], &nodes).is_err());
    }
}
