//! The synthetic pinna phantom with ground truth (issue 2).
//!
//! [`generate`] builds, deterministically from a seed:
//! 1. the **CT volume** of an obliquely truncated horn ([`geometry::EarShape`]) sampled at
//!    voxel centres, with about 60 **landmark dots** (0.3–1.0 mm diameter, a few voxels
//!    deep) painted as [`LANDMARK`] voxels on the visible inner (concave, +x-facing) face,
//!    each one 26-connected component of its own: a dot that would touch another or
//!    fall apart is moved ([`paint_dots`]), so generation succeeds for every seed;
//! 2. the CT landmarks as the extraction finds them ([`deform::landmarks`]), each
//!    matched to the dot it came from;
//! 3. the **ground-truth cycle** ([`deformation`]): true positions of every mesh node
//!    (numbering of [`HexMesh::from_volume`]) and every CT landmark at every instant;
//! 4. a **stereo rig** ([`rig`]) and the landmark **observations**: per instant a small
//!    rigid head motion, projection of the true landmark positions, Gaussian pixel
//!    noise, landmarks dropped when the dot faces away from a camera (more than 80°
//!    from its line of sight), is hidden by the ear itself, or at random.
//!
//! The painted position of a dot ([`Dot::position_m`]) is the centre of the painted
//! region: the inner-surface point moved half the dot depth into the wall. What the
//! cameras see is the deformed CT landmark centroid (so the stereo data and the CT
//! landmarks refer to the same material point); visibility is tested at the dot's
//! surface point with the deformed surface normal.
//!
//! The dots — placing, painting and moving them — are `dots`; the occlusion test of
//! the observations is `occlusion`.
//!
//! [`LANDMARK`]: deform::volume::LANDMARK

pub mod deformation;
mod dots;
pub mod geometry;
mod occlusion;
pub mod output;
pub mod rig;

use deform::landmarks::{extract_landmarks, CtLandmark};
use deform::volume::{Volume, TISSUE};
use deform::HexMesh;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

pub use deformation::{CycleParams, InstantMap};
pub use dots::paint_dots;
pub use geometry::EarShape;
use occlusion::Occupancy;
use rig::unit;
pub use rig::Rig;

/// Everything that configures the phantom. `Default` is the documented default.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhantomParams {
    /// Voxel edge, m (default 0.1 mm; tests use 0.25–0.4 mm).
    pub voxel_size_m: f64,
    /// Seed of every random choice (dot placement, head motion, noise, drops).
    pub seed: u64,
    /// Shape of the ear.
    pub shape: EarShape,
    /// Number of landmark dots to paint.
    pub landmark_count: usize,
    /// Smallest and largest dot diameter, m.
    pub dot_diameter_m: [f64; 2],
    /// Minimum centre-to-centre spacing of dots, m.
    pub dot_spacing_m: f64,
    /// Number of instants in the cycle.
    pub instants: usize,
    /// Pixel noise standard deviation, px.
    pub noise_px: f64,
    /// Probability that an otherwise visible landmark is dropped at random.
    pub drop_probability: f64,
    /// Standard deviation of the per-instant head rotation angle, rad.
    pub head_rotation_sigma_rad: f64,
    /// Standard deviation of the per-instant head translation per axis, m.
    pub head_translation_sigma_m: f64,
    /// Distance of the cameras from the ear, m.
    pub camera_distance_m: f64,
    /// Camera baseline, m.
    pub baseline_m: f64,
    /// Factor on the cycle's amplitude a(t) (default 1; 0 gives a cycle without
    /// deformation: only head motion and noise, for tests of the fits' rigid limit).
    #[serde(default = "unit_scale")]
    pub deformation_scale: f64,
}

fn unit_scale() -> f64 {
    1.0
}

impl Default for PhantomParams {
    fn default() -> Self {
        PhantomParams {
            voxel_size_m: 1e-4,
            seed: 1,
            shape: EarShape::default(),
            landmark_count: 60,
            dot_diameter_m: [0.3e-3, 1.0e-3],
            dot_spacing_m: 1.8e-3,
            instants: 9,
            noise_px: 1.0,
            drop_probability: 0.03,
            head_rotation_sigma_rad: 0.3f64.to_radians(),
            head_translation_sigma_m: 0.1e-3,
            camera_distance_m: 0.6,
            baseline_m: 0.1,
            deformation_scale: 1.0,
        }
    }
}

/// Errors of phantom generation.
#[derive(Debug, thiserror::Error)]
pub enum PhantomError {
    /// A parameter out of range.
    #[error("phantom parameter `{field}`: {problem}")]
    Param {
        field: &'static str,
        problem: String,
    },
    /// Something in the generated data failed a consistency check.
    #[error("phantom: {0}")]
    Inconsistent(String),
    /// From the deform crate.
    #[error(transparent)]
    Deform(#[from] deform::DeformError),
    /// Writing files.
    #[error("{path}: {message}")]
    Write {
        path: std::path::PathBuf,
        message: String,
    },
}

/// One painted landmark dot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dot {
    /// Azimuth on the ear (from +x), rad.
    pub phi_rad: f64,
    /// Height, m.
    pub z_m: f64,
    /// Diameter, m.
    pub diameter_m: f64,
    /// Depth into the wall, m.
    pub depth_m: f64,
    /// Point on the inner surface, m.
    pub surface_m: [f64; 3],
    /// Inner-surface normal (into the air of the horn).
    pub normal: [f64; 3],
    /// Centre of the painted region, m.
    pub position_m: [f64; 3],
    /// Number of voxels painted.
    pub voxels: usize,
    /// Id of the CT landmark extracted from this dot.
    pub ct_id: usize,
}

/// One stereo observation: landmark `observed_id` at `frame`, pixels in both images.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observation {
    /// Instant (frame) index.
    pub frame: usize,
    /// Observed landmark id (see the correspondence table).
    pub observed_id: usize,
    /// Left pixel (x, y).
    pub left_px: [f64; 2],
    /// Right pixel (x, y).
    pub right_px: [f64; 2],
}

/// Ground truth of the cycle.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    /// Amplitude a(t) of each instant.
    pub amplitude: Vec<f64>,
    /// True node positions `[instant][node]`, CT frame, m.
    pub nodes_m: Vec<Vec<[f64; 3]>>,
    /// True CT-landmark positions `[instant][ct_id]`, CT frame, m.
    pub landmarks_m: Vec<Vec<[f64; 3]>>,
    /// True ear-canal entrance per instant, CT frame, m.
    pub ear_canal_m: Vec<[f64; 3]>,
    /// Rigid head motion per instant (world = R·ct + t about the rig's frame).
    pub head_rotation: Vec<[[f64; 3]; 3]>,
    /// Head translation per instant, m.
    pub head_translation_m: Vec<[f64; 3]>,
    /// Largest relative edge-length change of the mesh at each instant.
    pub max_edge_strain: Vec<f64>,
    /// Displacement of the tip node at each instant, m.
    pub tip_displacement_m: Vec<f64>,
}

/// The generated phantom.
#[derive(Clone, Debug)]
pub struct Phantom {
    /// The parameters it was made from.
    pub params: PhantomParams,
    /// CT volume.
    pub volume: Volume,
    /// Its hex mesh (the node numbering of the ground truth).
    pub mesh: HexMesh,
    /// The painted dots.
    pub dots: Vec<Dot>,
    /// The CT landmarks as extracted.
    pub ct_landmarks: Vec<CtLandmark>,
    /// Observed id of each CT landmark (`observed_id[ct_id]`).
    pub observed_id: Vec<usize>,
    /// The rig.
    pub rig: Rig,
    /// Observations, sorted by (frame, observed id).
    pub observations: Vec<Observation>,
    /// Ground truth.
    pub truth: GroundTruth,
    /// The cycle's parameters.
    pub cycle: CycleParams,
}

fn check_params(p: &PhantomParams) -> Result<(), PhantomError> {
    let bad = |field, problem: String| Err(PhantomError::Param { field, problem });
    if !(p.voxel_size_m > 0.0 && p.voxel_size_m <= 1e-3) {
        return bad(
            "voxel_size_m",
            format!("expected 0 < h ≤ 1 mm, got {} m", p.voxel_size_m),
        );
    }
    if !(0.4e-3..=0.6e-3).contains(&p.shape.wall_m) {
        return bad(
            "wall_m",
            format!("expected 0.4–0.6 mm, got {} m", p.shape.wall_m),
        );
    }
    if !(21e-3..=26e-3).contains(&p.shape.length_m) {
        return bad(
            "length_m",
            format!("expected 21–26 mm, got {} m", p.shape.length_m),
        );
    }
    if p.landmark_count < 3 {
        return bad(
            "landmark_count",
            format!("at least 3 landmarks needed, got {}", p.landmark_count),
        );
    }
    if p.instants < 2 {
        return bad(
            "instants",
            format!("at least 2 instants needed, got {}", p.instants),
        );
    }
    if !(p.deformation_scale >= 0.0 && p.deformation_scale <= 1.0) {
        return bad(
            "deformation_scale",
            format!("expected 0–1, got {}", p.deformation_scale),
        );
    }
    if !(p.noise_px >= 0.0 && p.noise_px.is_finite()) {
        return bad("noise_px", format!("expected ≥ 0, got {}", p.noise_px));
    }
    Ok(())
}

/// Samples the volume of `shape` at voxel centres (parallel over slices, deterministic).
pub fn voxelise_shape(shape: &EarShape, h: f64) -> Result<Volume, PhantomError> {
    let (lo, hi) = shape.bounding_box();
    let pad = 2;
    let dims = [0, 1, 2].map(|d| ((hi[d] - lo[d]) / h).ceil() as usize + 2 * pad);
    let origin = [0, 1, 2].map(|d| lo[d] - pad as f64 * h);
    let mut volume = Volume::new(dims, h, origin)?;
    let [nx, ny, _] = dims;
    let slab = nx * ny;
    let v = &volume;
    let labels: Vec<u8> = (0..dims[2])
        .into_par_iter()
        .flat_map_iter(|k| {
            (0..slab).map(move |ij| {
                let c = v.voxel_centre([ij % nx, ij / nx, k]);
                if shape.contains(c) {
                    TISSUE
                } else {
                    0
                }
            })
        })
        .collect();
    volume.labels = labels;
    Ok(volume)
}

/// Small random rotation (axis uniform, angle normal with σ) as a matrix.
fn random_rotation(rng: &mut ChaCha8Rng, sigma: f64) -> [[f64; 3]; 3] {
    let normal = Normal::new(0.0, 1.0).expect("unit normal");
    let axis: [f64; 3] = [normal.sample(rng), normal.sample(rng), normal.sample(rng)];
    let angle = sigma * normal.sample(rng);
    let axis = Vector3::from(axis);
    let r = Rotation3::from_scaled_axis(axis * (angle / axis.norm().max(1e-300)));
    std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)]))
}

/// Generates the phantom.
pub fn generate(params: &PhantomParams) -> Result<Phantom, PhantomError> {
    check_params(params)?;
    let shape = &params.shape;
    let h = params.voxel_size_m;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);

    // 1. CT volume and dots.
    let mut volume = voxelise_shape(shape, h)?;
    let (mut dots, _moved) = paint_dots(params, &mut volume, &mut rng)?;
    volume.validate("phantom")?;

    // 2. CT landmarks, matched to dots by nearest painted position.
    let ct_landmarks = extract_landmarks(&volume)?;
    if ct_landmarks.len() != dots.len() {
        return Err(PhantomError::Inconsistent(format!(
            "{} dots painted but {} landmark components found (dots merged or vanished)",
            dots.len(),
            ct_landmarks.len()
        )));
    }
    for lm in &ct_landmarks {
        let (best, d) = dots
            .iter()
            .enumerate()
            .map(|(i, dot)| {
                (
                    i,
                    (Vector3::from(dot.position_m) - Vector3::from(lm.centroid_m)).norm(),
                )
            })
            .fold(
                (usize::MAX, f64::INFINITY),
                |a, b| if b.1 < a.1 { b } else { a },
            );
        if dots[best].ct_id != usize::MAX || d > 0.5 * params.dot_spacing_m {
            return Err(PhantomError::Inconsistent(format!(
                "CT landmark {} does not match a dot (nearest at {:.3} mm)",
                lm.id,
                d * 1e3
            )));
        }
        dots[best].ct_id = lm.id;
    }

    // 3. Mesh and ground truth.
    let mesh = HexMesh::from_volume(&volume)?;
    let hinge_radius = shape.mid_radius(10e-3);
    let mut cycle = CycleParams::for_ear(shape.length_m, hinge_radius);
    cycle.instants = params.instants;
    let tip_node = (0..mesh.node_count())
        .max_by(|&a, &b| {
            mesh.nodes[a][2]
                .total_cmp(&mesh.nodes[b][2])
                .then(b.cmp(&a))
        })
        .expect("mesh has nodes");
    let mut truth = GroundTruth {
        amplitude: Vec::new(),
        nodes_m: Vec::new(),
        landmarks_m: Vec::new(),
        ear_canal_m: Vec::new(),
        head_rotation: Vec::new(),
        head_translation_m: Vec::new(),
        max_edge_strain: Vec::new(),
        tip_displacement_m: Vec::new(),
    };
    let rig_target = [0.0, 0.0, 0.5 * shape.length_m];
    let rig = Rig::new(rig_target, params.camera_distance_m, params.baseline_m);
    let normal_noise = Normal::new(0.0, params.noise_px.max(0.0)).expect("σ ≥ 0");
    let mut perm: Vec<usize> = (0..ct_landmarks.len()).collect();
    perm.shuffle(&mut rng);
    let observed_id: Vec<usize> = perm.iter().map(|&p| p + 1).collect();
    let mut observations = Vec::new();
    let dot_of_ct: Vec<&Dot> = {
        let mut v: Vec<Option<&Dot>> = vec![None; ct_landmarks.len()];
        for d in &dots {
            v[d.ct_id] = Some(d);
        }
        v.into_iter()
            .map(|d| d.expect("every CT landmark has a dot"))
            .collect()
    };
    let voxel_centres: Vec<[f64; 3]> = mesh
        .element_voxel
        .iter()
        .map(|&v| volume.voxel_centre(volume.ijk(v)))
        .collect();

    for t in 0..params.instants {
        let a = params.deformation_scale * cycle.amplitude(t);
        let map = InstantMap::new(&cycle, a);
        let nodes: Vec<[f64; 3]> = mesh.nodes.par_iter().map(|&p| map.apply(p)).collect();
        let landmarks: Vec<[f64; 3]> = ct_landmarks
            .iter()
            .map(|l| map.apply(l.centroid_m))
            .collect();
        let strain = mesh
            .elements
            .par_iter()
            .map(|e| max_edge_strain(&mesh.nodes, &nodes, e))
            .reduce(|| 0.0, f64::max);
        truth
            .tip_displacement_m
            .push((Vector3::from(nodes[tip_node]) - Vector3::from(mesh.nodes[tip_node])).norm());
        truth.max_edge_strain.push(strain);
        truth.ear_canal_m.push(map.apply(shape.ear_canal()));
        truth.amplitude.push(a);

        // Head motion about the rig target: world = R (p − target) + target + t.
        let rot = random_rotation(&mut rng, params.head_rotation_sigma_rad);
        let rot_m = Matrix3::from_row_slice(rot.as_flattened());
        let tr = [0; 3].map(|_| {
            params.head_translation_sigma_m * Normal::new(0.0, 1.0).expect("unit").sample(&mut rng)
        });
        let to_world = |p: [f64; 3]| {
            let q = rot_m
                * Vector3::new(
                    p[0] - rig_target[0],
                    p[1] - rig_target[1],
                    p[2] - rig_target[2],
                );
            [
                q[0] + rig_target[0] + tr[0],
                q[1] + rig_target[1] + tr[1],
                q[2] + rig_target[2] + tr[2],
            ]
        };
        let world_tissue: Vec<[f64; 3]> = nodes
            .par_iter()
            .copied()
            .chain(voxel_centres.par_iter().map(|&c| map.apply(c)))
            .map(to_world)
            .collect();
        let occupancy = Occupancy::new(&world_tissue, h);
        let cos_limit = 80f64.to_radians().cos();
        for (ct_id, dot) in dot_of_ct.iter().enumerate() {
            // Draw every random number whether or not the landmark is seen, so the
            // stream (and hence all later draws) does not depend on visibility.
            let drop = rng.random_bool(params.drop_probability.clamp(0.0, 1.0));
            let noise = [0; 4].map(|_| normal_noise.sample(&mut rng));
            let surface = to_world(map.apply(dot.surface_m));
            let ahead =
                to_world(map.apply([0, 1, 2].map(|d| dot.surface_m[d] + 1e-5 * dot.normal[d])));
            let n = unit((Vector3::from(ahead) - Vector3::from(surface)).into());
            let visible_from = |centre: [f64; 3]| {
                let to_cam = unit((Vector3::from(centre) - Vector3::from(surface)).into());
                let facing = (0..3).map(|d| n[d] * to_cam[d]).sum::<f64>() > cos_limit;
                let start = [0, 1, 2].map(|d| surface[d] + 2.0 * h * to_cam[d]);
                facing && !occupancy.blocked(start, to_cam, 40e-3)
            };
            if drop || !visible_from(rig.left.centre) || !visible_from(rig.right.centre) {
                continue;
            }
            let Some((l, r)) = rig.project(to_world(landmarks[ct_id])) else {
                continue;
            };
            observations.push(Observation {
                frame: t,
                observed_id: observed_id[ct_id],
                left_px: [l[0] + noise[0], l[1] + noise[1]],
                right_px: [r[0] + noise[2], r[1] + noise[3]],
            });
        }
        truth.nodes_m.push(nodes);
        truth.landmarks_m.push(landmarks);
        truth.head_rotation.push(rot);
        truth.head_translation_m.push(tr);
    }
    observations.sort_by_key(|o| (o.frame, o.observed_id));
    Ok(Phantom {
        params: params.clone(),
        volume,
        mesh,
        dots,
        ct_landmarks,
        observed_id,
        rig,
        observations,
        truth,
        cycle,
    })
}

/// Largest relative change of the 12 edge lengths of one hex.
fn max_edge_strain(before: &[[f64; 3]], after: &[[f64; 3]], e: &[usize; 8]) -> f64 {
    const EDGES: [(usize, usize); 12] = [
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 0),
        (4, 5),
        (5, 6),
        (6, 7),
        (7, 4),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ];
    EDGES
        .iter()
        .map(|&(a, b)| {
            let l0 = (Vector3::from(before[e[a]]) - Vector3::from(before[e[b]])).norm();
            let l1 = (Vector3::from(after[e[a]]) - Vector3::from(after[e[b]])).norm();
            (l1 / l0 - 1.0).abs()
        })
        .fold(0.0, f64::max)
}
