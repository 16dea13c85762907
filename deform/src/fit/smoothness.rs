//! The smoothness measure of the 25 % rule (thesis 4.1–4.3), on the part of the ear
//! above the antitragus.
//!
//! * **Above the antitragus** ([`above_antitragus`]): [`Antitragus::Auto`] aligns the
//!   marching-cubes surface by PCA and sweeps a plane down (A.3.1, A.3.3); a height is
//!   a CT-frame z. Where the sweep fails on the marching-cubes surface, it is repeated
//!   on the voxel faces of the mesh: a wall only 1–2 voxels thick (0.5 mm at 0.3–0.4 mm
//!   voxels) touches itself only at voxel edges and corners, where marching cubes
//!   leaves the surface in fragments (0.3 mm: two pieces already at the start plane;
//!   0.4 mm: the largest piece, which is aligned, is a fragment), while the voxel faces
//!   share the mesh nodes there and stay one piece.
//! * **Energy** ([`SmoothnessMeasure::Energy`]): `gᵀ(ΦᵀK_srfΦ)g` on the boundary quads
//!   above it (eq. 3.30–3.45; the quads move exactly with U = Φg).
//! * **Curvature** ([`SmoothnessMeasure::Curvature`]): the mean maximum principal
//!   curvature (A.3.4) of the marching-cubes vertices above it, embedded in their hex
//!   elements (trilinear) and moved as `p + Bg` at every θ. On a large surface the mean
//!   is taken over every k-th vertex, at most `max_vertices` (each keeps its full
//!   neighbourhood): the mean of 50 000 per-vertex values estimates the full mean far
//!   below the variation the 25 % rule reads, and the same vertices serve every θ, so
//!   the curve stays smooth (BENCHMARKS.md compares the chosen θ with all vertices).
//!
//! A measure is built once per CT model; [`SmoothnessMeasure::on_space`] projects it on
//! a landmark space (ΦᵀK_srfΦ, or the embedded basis B), and the two together give the
//! measure of any coefficient vector g, with U itself never formed.

use crate::elasticity::SymCsc;
use crate::fit::landmark_space::quadratic_form;
use crate::fit::{FitError, LandmarkSpace};
use crate::mesh::HexMesh;
use crate::quality::{surface_stiffness_of, CurvatureStencil, Neighbourhood};
use crate::surface::{
    align_principal, boundary_triangles, marching_surface, plane_sweep, AlignParams, Alignment,
    EmbeddedBasis, Embedding, MarchingParams, SweepParams, TriSurface,
};
use crate::volume::Volume;
use crate::{DeformError, Result};

/// Where the antitragus ends (the smoothness is measured above it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Antitragus {
    /// Found by the plane sweep (A.3.3; module doc).
    Auto,
    /// A CT-frame height z, metres.
    HeightM(f64),
}

/// A predicate on CT-frame points: above the antitragus.
pub type Above = Box<dyn Fn([f64; 3]) -> bool + Sync>;

/// The part of the ear above the antitragus, as a predicate on CT-frame points (module
/// doc).
pub fn above_antitragus(volume: &Volume, mesh: &HexMesh, rule: Antitragus) -> Result<Above> {
    match rule {
        Antitragus::HeightM(z) => Ok(Box::new(move |p: [f64; 3]| p[2] > z)),
        Antitragus::Auto => {
            let sweep_on = |s: &TriSurface| -> Result<(Alignment, f64)> {
                let al = align_principal(&s.vertices, &AlignParams::default())?;
                let aligned = TriSurface {
                    vertices: s.vertices.iter().map(|p| al.apply(*p)).collect(),
                    triangles: s.triangles.clone(),
                };
                let sweep = plane_sweep(&aligned, &SweepParams::default())?;
                Ok((al, sweep.z_cut_m))
            };
            let marching = marching_surface(volume, &MarchingParams::default())?;
            let (al, z_cut) = match sweep_on(&marching) {
                Ok(found) => found,
                Err(on_marching) => {
                    let faces = boundary_triangles(mesh, |_| true).surface;
                    sweep_on(&faces).map_err(|on_faces| FitError::NoAntitragus {
                        on_marching: on_marching.to_string(),
                        on_faces: on_faces.to_string(),
                    })?
                }
            };
            Ok(Box::new(move |p: [f64; 3]| al.apply(p)[2] > z_cut))
        }
    }
}

fn nothing_above() -> DeformError {
    FitError::NothingAboveAntitragus.into()
}

/// The smoothness measure of a CT model (module doc).
pub enum SmoothnessMeasure {
    /// Strain energy of the surface above the antitragus.
    Energy {
        /// K_srf of the boundary quads above the antitragus (3n × 3n).
        k_srf: SymCsc,
    },
    /// Mean k_max of the marching-cubes surface above the antitragus.
    Curvature {
        stencil: CurvatureStencil,
        embedding: Embedding,
        /// The vertices the mean k_max is taken over.
        sample: Vec<usize>,
        /// The mean k_max of the undeformed surface (1/m).
        undeformed: f64,
    },
}

/// A [`SmoothnessMeasure`] projected on one landmark space.
pub enum SpaceSmoothness {
    /// ΦᵀK_srfΦ (3l × 3l, column-major).
    Energy { projected: Vec<f64> },
    /// The curvature surface's vertices as `p + Bg`.
    Curvature { basis: EmbeddedBasis },
}

impl SmoothnessMeasure {
    /// The energy measure on the boundary quads whose nodes are all `above`.
    pub fn energy(mesh: &HexMesh, above: &Above) -> Result<Self> {
        let quads = boundary_triangles(mesh, |q| q.iter().all(|&n| above(mesh.nodes[n])));
        if quads.surface.triangles.is_empty() {
            return Err(nothing_above());
        }
        let k_srf = surface_stiffness_of(&quads, mesh.node_count())?;
        Ok(SmoothnessMeasure::Energy { k_srf })
    }

    /// The curvature measure on the marching-cubes triangles whose corners are all
    /// `above`, averaged over at most `max_vertices` vertices (0: all).
    pub fn curvature(
        volume: &Volume,
        mesh: &HexMesh,
        above: &Above,
        max_vertices: usize,
    ) -> Result<Self> {
        let s = marching_surface(volume, &MarchingParams::default())?;
        let (top, _) = s.subset(|t| s.triangles[t].iter().all(|&v| above(s.vertices[v])));
        if top.triangles.is_empty() {
            return Err(nothing_above());
        }
        let stencil = CurvatureStencil::new(&top, Neighbourhood::default())?;
        let embedding = Embedding::new(&top.vertices, volume, mesh)?;
        let n = top.vertices.len();
        let stride = match max_vertices {
            0 => 1,
            m => n.div_ceil(m).max(1),
        };
        let sample: Vec<usize> = (0..n).step_by(stride).collect();
        let undeformed = stencil.mean_k_max_at(&top.vertices, &sample)?;
        Ok(SmoothnessMeasure::Curvature {
            stencil,
            embedding,
            sample,
            undeformed,
        })
    }

    /// The measure of the undeformed ear (the 25 % rule's lower end).
    pub fn undeformed(&self) -> f64 {
        match self {
            SmoothnessMeasure::Energy { .. } => 0.0,
            SmoothnessMeasure::Curvature { undeformed, .. } => *undeformed,
        }
    }

    /// The measure projected on `space` (built on `mesh`).
    pub fn on_space(&self, mesh: &HexMesh, space: &LandmarkSpace) -> Result<SpaceSmoothness> {
        Ok(match self {
            SmoothnessMeasure::Energy { k_srf } => SpaceSmoothness::Energy {
                projected: space.project(k_srf)?,
            },
            SmoothnessMeasure::Curvature { embedding, .. } => SpaceSmoothness::Curvature {
                basis: embedding.basis(mesh, space.phi().as_ref())?,
            },
        })
    }

    /// Smoothness of the fit `U = Φg`: the energy `gᵀ(ΦᵀK_srfΦ)g`, or the mean k_max
    /// of the embedded surface moved to `p + Bg` (U itself is not formed). `moved` is
    /// scratch.
    pub fn value(&self, on: &SpaceSmoothness, g: &[f64], moved: &mut Vec<[f64; 3]>) -> Result<f64> {
        match (self, on) {
            (SmoothnessMeasure::Energy { .. }, SpaceSmoothness::Energy { projected }) => {
                Ok(quadratic_form(projected, g))
            }
            (
                SmoothnessMeasure::Curvature {
                    stencil, sample, ..
                },
                SpaceSmoothness::Curvature { basis },
            ) => {
                moved.resize(basis.len(), [0.0; 3]);
                basis.positions_into(g, moved);
                stencil.mean_k_max_at(moved, sample)
            }
            _ => Err(mismatch()),
        }
    }

    /// [`Self::value`] for `count` coefficient vectors (column t is
    /// `coefficients[t·m .. (t + 1)·m]`). The curvature measure moves the embedded
    /// surface for a block of θ values at once ([`EmbeddedBasis::positions_many`]),
    /// reading the 3v × m basis once per block instead of once per θ: at 0.1 mm that
    /// pass was half of the curvature sweep's time.
    pub fn sweep(
        &self,
        on: &SpaceSmoothness,
        coefficients: &[f64],
        count: usize,
    ) -> Result<Vec<f64>> {
        // Coefficients per θ (at least 1, so that the chunk sizes below are valid).
        let m = (coefficients.len() / count.max(1)).max(1);
        match (self, on) {
            (SmoothnessMeasure::Energy { .. }, SpaceSmoothness::Energy { .. }) => coefficients
                .chunks_exact(m)
                .map(|g| self.value(on, g, &mut Vec::new()))
                .collect(),
            (
                SmoothnessMeasure::Curvature {
                    stencil, sample, ..
                },
                SpaceSmoothness::Curvature { basis },
            ) => {
                // 16 θ per pass: 16 position sets of the surface (75 MB at 0.1 mm).
                const THETAS_PER_PASS: usize = 16;
                let mut moved = Vec::new();
                let mut out = Vec::with_capacity(count);
                for block in coefficients.chunks(THETAS_PER_PASS * m) {
                    let positions = basis.positions_many(block, block.len() / m)?;
                    for t in 0..positions.count() {
                        positions.positions_into(t, &mut moved);
                        out.push(stencil.mean_k_max_at(&moved, sample)?);
                    }
                }
                Ok(out)
            }
            _ => Err(mismatch()),
        }
    }
}

fn mismatch() -> DeformError {
    DeformError::Unsupported {
        what: "smoothness: the projection is of another measure (use SmoothnessMeasure::on_space)",
    }
}
