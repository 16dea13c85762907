//! Reading one cycle's inputs: the CT model (volume → hex mesh, landmark dots), the
//! correspondence table, and the observations triangulated into the left camera frame
//! with their covariances (thesis 3.1.1–3.1.3, A.1, A.5).

use super::config::Cycle;
use anyhow::{bail, Context, Result};
use deform::landmarks::{extract_landmarks, CtLandmark};
use deform::mesh::HexMesh;
use deform::registration::FrameObservation;
use deform::smallmat::M3;
use deform::stereo::{Calibration, PixelCovariance, StereoRig};
use deform::volume::Volume;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The CT model of the ear.
pub struct Model {
    pub volume: Volume,
    /// One hex8 per solid voxel (`HexMesh::from_volume`).
    pub mesh: HexMesh,
    /// Landmark dots in scan order (ids 0, 1, …).
    pub landmarks: Vec<CtLandmark>,
}

/// Reads the labelled CT volume and extracts its landmark dots (at least 3).
pub fn read_ct(ct: &Path) -> Result<(Volume, Vec<CtLandmark>)> {
    let volume = deform::volume_io::read_any(ct, &Default::default())
        .with_context(|| format!("reading the CT volume {}", ct.display()))?;
    let landmarks = extract_landmarks(&volume)?;
    if landmarks.len() < 3 {
        bail!(
            "{}: {} landmark dots (label 2) found, at least 3 are needed for a fit",
            ct.display(),
            landmarks.len()
        );
    }
    Ok((volume, landmarks))
}

/// Reads the labelled CT volume, extracts the landmark dots and builds the mesh.
pub fn load_model(ct: &Path) -> Result<Model> {
    let (volume, landmarks) = read_ct(ct)?;
    let mesh = HexMesh::from_volume(&volume)
        .with_context(|| format!("{}: building the hex mesh", ct.display()))?;
    Ok(Model {
        volume,
        mesh,
        landmarks,
    })
}

/// `ct_id,observed_id` → observed id → CT landmark index.
pub fn read_correspondence(path: &Path, ct_landmarks: usize) -> Result<HashMap<String, usize>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the correspondence table", path.display()))?;
    let mut rows = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = rows
        .next()
        .with_context(|| format!("{}: empty file, expected ct_id,observed_id", path.display()))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |n: &str| {
        names.iter().position(|c| *c == n).with_context(|| {
            format!(
                "{}: header `{header}` has no column `{n}` (expected ct_id,observed_id)",
                path.display()
            )
        })
    };
    let (c_ct, c_obs) = (col("ct_id")?, col("observed_id")?);
    let mut map = HashMap::new();
    for (i, line) in rows {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let (Some(ct), Some(obs)) = (f.get(c_ct), f.get(c_obs)) else {
            bail!("{}: line {}: expected two columns", path.display(), i + 1);
        };
        let ct: usize = ct.parse().with_context(|| {
            format!(
                "{}: line {}: ct_id `{ct}` is not a landmark index",
                path.display(),
                i + 1
            )
        })?;
        if ct >= ct_landmarks {
            bail!(
                "{}: line {}: ct_id {ct}, but the CT volume has {ct_landmarks} landmark dots (ids 0–{})",
                path.display(),
                i + 1,
                ct_landmarks - 1
            );
        }
        if map.insert(obs.to_string(), ct).is_some() {
            bail!(
                "{}: line {}: observed id `{obs}` appears twice",
                path.display(),
                i + 1
            );
        }
    }
    Ok(map)
}

/// Triangulated observations of every frame.
pub struct Observations {
    /// Frames in increasing frame number.
    pub frames: Vec<FrameObservation>,
    /// Covariance (left camera frame, m²) of each observed point, `[frame index][point]`.
    pub covariances: Vec<Vec<M3>>,
}

/// Reads the calibration and the observations and triangulates every point with its
/// covariance (isotropic pixel noise `pixel_sigma_px`).
pub fn triangulate_observations(cycle: &Cycle, pixel_sigma_px: f64) -> Result<Observations> {
    let calibration = Calibration::read(&cycle.calibration)?;
    let rig = StereoRig::new(calibration)
        .with_context(|| format!("{}: rectifying the rig", cycle.calibration.display()))?;
    let rows = deform::stereo::read_frame_pixel_pairs(&cycle.observations)?;
    if rows.is_empty() {
        bail!("{}: no observations", cycle.observations.display());
    }
    let pc = PixelCovariance::isotropic(pixel_sigma_px);
    // Per frame: (observed id, point) and its covariance, in file order.
    type FramePoints = (Vec<(String, [f64; 3])>, Vec<M3>);
    let mut by_frame: BTreeMap<usize, FramePoints> = BTreeMap::new();
    for r in rows {
        let p = rig
            .triangulate(r.pair.left, r.pair.right, &pc)
            .with_context(|| {
                format!(
                    "{}: frame {}, landmark `{}`",
                    cycle.observations.display(),
                    r.frame,
                    r.pair.id
                )
            })?;
        let e = by_frame.entry(r.frame).or_default();
        e.0.push((r.pair.id, p.xyz));
        e.1.push(p.cov);
    }
    let mut frames = Vec::new();
    let mut covariances = Vec::new();
    for (frame, (points, cov)) in by_frame {
        frames.push(FrameObservation { frame, points });
        covariances.push(cov);
    }
    Ok(Observations {
        frames,
        covariances,
    })
}

/// The frame numbers in an observations file (cheap: no triangulation), for planning.
pub fn observed_frames(path: &Path) -> Result<Vec<usize>> {
    let rows = deform::stereo::read_frame_pixel_pairs(path)?;
    let mut frames: Vec<usize> = rows.iter().map(|r| r.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    if frames.is_empty() {
        bail!("{}: no observations", path.display());
    }
    Ok(frames)
}

/// The ear-canal point must lie in the CT volume's box and in air (a source inside
/// tissue has no acoustic field to radiate into); checked before any long computation.
pub fn check_ear_canal(v: &Volume, cycle: &Cycle) -> Result<()> {
    let p = cycle.ear_canal_m;
    let mm = p.map(|x| x * 1e3);
    let lo = v.origin_m;
    let hi: [f64; 3] = std::array::from_fn(|a| lo[a] + v.dims[a] as f64 * v.voxel_size_m);
    if (0..3).any(|a| p[a] < lo[a] || p[a] > hi[a]) {
        bail!(
            "input.ear_canal_mm = {mm:?} lies outside the CT volume {} (box {:?}–{:?} mm); give the ear-canal entrance in millimetres in the CT frame",
            cycle.ct.display(),
            lo.map(|x| x * 1e3),
            hi.map(|x| x * 1e3)
        );
    }
    let idx: [usize; 3] =
        std::array::from_fn(|a| (((p[a] - lo[a]) / v.voxel_size_m) as usize).min(v.dims[a] - 1));
    let label = v.labels[v.index(idx[0], idx[1], idx[2])];
    if Volume::is_solid_label(label) {
        bail!(
            "input.ear_canal_mm = {mm:?} lies inside tissue of {} (voxel {idx:?} has label {label}); move it into the air of the ear canal",
            cycle.ct.display()
        );
    }
    Ok(())
}
