//! Reading one cycle's inputs: the CT model (volume → hex mesh, landmark dots), the
//! correspondence table, and the observations triangulated into the left camera frame
//! with their covariances (thesis 3.1.1–3.1.3, A.1, A.5).

use super::config::Cycle;
use anyhow::{bail, Context, Result};
use deform::landmarks::{extract_landmarks, CtLandmark};
use deform::mesh::HexMesh;
use deform::registration::FrameObservation;
use deform::stereo::{PixelCovariance, Rig, Tracks};
use deform::volume::Volume;
use nalgebra::Vector3;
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
    let volume = read_volume(ct)?;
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

/// Reads a labelled volume in any supported format (`deform::volume_io::read_any`).
pub fn read_volume(path: &Path) -> Result<Volume> {
    deform::volume_io::read_any(path, &Default::default())
        .with_context(|| format!("reading the CT volume {}", path.display()))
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

/// A row of the correspondence table.
#[derive(serde::Deserialize)]
struct CorrespondenceRow {
    ct_id: usize,
    observed_id: String,
}

/// `ct_id,observed_id` → observed id → CT landmark index. Read with
/// [`pinna_util::csv`] (header by name, `#` and blank lines skipped, fields trimmed).
pub fn read_correspondence(path: &Path, ct_landmarks: usize) -> Result<HashMap<String, usize>> {
    use pinna_util::csv::{Header, Table};
    let text = deform::limits::read_text(path)
        .with_context(|| format!("{}: cannot read the correspondence table", path.display()))?;
    let expected = "ct_id,observed_id";
    let table = Table::parse(path, &text, Header::Exact, expected)?;
    table.require(&["ct_id", "observed_id"], expected)?;
    let mut map = HashMap::new();
    // CT id → (observed id, line): one CT dot is one physical landmark.
    let mut by_ct: HashMap<usize, (String, u64)> = HashMap::new();
    for row in table.rows::<CorrespondenceRow>(&["ct_id", "observed_id"])? {
        let (line, ct, obs) = (row.line, row.value.ct_id, row.value.observed_id);
        if ct >= ct_landmarks {
            // Found by the property test: no dots at all must not underflow the message.
            let ids = match ct_landmarks {
                0 => "none".to_string(),
                n => format!("ids 0–{}", n - 1),
            };
            bail!(
                "{}: line {line}: ct_id {ct}, but the CT volume has {ct_landmarks} landmark dots ({ids})",
                path.display(),
            );
        }
        if map.insert(obs.clone(), ct).is_some() {
            bail!(
                "{}: line {line}: observed id `{obs}` appears twice",
                path.display(),
            );
        }
        if let Some((other, first)) = by_ct.insert(ct, (obs.clone(), line)) {
            bail!(
                "{}: line {line}: ct_id {ct} is mapped to observed id `{obs}`, but line {first} maps it to `{other}`; expected each CT landmark once",
                path.display(),
            );
        }
    }
    if map.is_empty() {
        bail!(
            "{}: no rows under the header; expected one `ct_id,observed_id` row per landmark (at least 3)",
            path.display()
        );
    }
    Ok(map)
}

/// Triangulated observations of every frame.
pub struct Observations {
    /// Frames in increasing frame number.
    pub frames: Vec<FrameObservation>,
    /// Covariance (left camera frame, m²) of each observed point, `[frame index][point]`.
    pub covariances: Vec<Vec<[[f64; 3]; 3]>>,
}

/// A closed triangle surface (STL binary or ASCII, PLY, OBJ) as triangle corners,
/// metres (`unit_m` per file unit); an open surface is refused with where its holes are,
/// a surface that crosses itself is said on stderr with where.
pub fn read_surface(path: &Path, unit_m: f64) -> Result<Vec<[[f64; 3]; 3]>> {
    let mesh = deform::volume_io::triangles::read_mesh(path, unit_m)?;
    if let Some(report) = mesh.open_surface_report() {
        bail!("{}: {report}", path.display());
    }
    // Overlapping shells still bound one solid (the cut cells and the voxeliser take
    // the non-zero winding number), so a crossing is said, not refused.
    if let Some(report) = mesh.self_crossing_report() {
        eprintln!(
            "warning: {}: {report}; the solid is taken where the winding number is not zero \
             (the union of overlapping shells), check a fold or a wall pushed through another",
            path.display()
        );
    }
    Ok(mesh
        .triangles
        .iter()
        .map(|t| t.map(|v| mesh.vertices[v]))
        .collect())
}

/// The calibration of a cycle: OpenCV JSON or DLT coefficients.
pub fn read_rig(cycle: &Cycle) -> Result<Rig> {
    Rig::read_pair(&cycle.calibration, cycle.cameras)
        .with_context(|| format!("reading the calibration {}", cycle.calibration.display()))
}

/// The observations of a cycle in any supported track format (pinna CSV, DLTdv
/// `xypts.csv`, DeepLabCut folder), its two cameras.
pub fn read_tracks(cycle: &Cycle) -> Result<Tracks> {
    Ok(deform::stereo::read_observations_pair(
        &cycle.observations,
        cycle.cameras,
    )?)
}

/// One line saying what was read and what was dropped (for the user).
pub fn tracks_summary(path: &Path, t: &Tracks) -> String {
    let frames: std::collections::BTreeSet<usize> = t.rows.iter().map(|r| r.frame).collect();
    let mut s = format!(
        "{}: {:?} tracks, {} points seen by both cameras in {} frames",
        path.display(),
        t.format,
        t.rows.len(),
        frames.len()
    );
    if t.dropped_total() > 0 {
        let list: Vec<String> = t
            .dropped
            .iter()
            .filter(|d| d.count > 0)
            .map(|d| format!("{} × {} ({})", d.name, d.count, d.reason))
            .collect();
        s.push_str(&format!(
            "; dropped {}: {}",
            t.dropped_total(),
            list.join(", ")
        ));
    }
    for d in t.dropped.iter().filter(|d| d.count == 0) {
        s.push_str(&format!("; {}: {}", d.name, d.reason));
    }
    s
}

/// Plausible extent of one frame's landmarks, metres: an ear's landmarks span 1 mm to
/// 0.5 m (a whole head and then some).
const LANDMARK_EXTENT_M: std::ops::RangeInclusive<f64> = 1e-3..=0.5;

/// Triangulates `rows` with `rig` (points scaled to metres by the calibration's unit)
/// and checks each frame's extent for a unit slip.
fn triangulate_rows(
    cycle: &Cycle,
    rig: &Rig,
    rows: Vec<deform::stereo::FramePixelPair>,
    pc: &PixelCovariance,
) -> Result<Observations> {
    let s = cycle.calibration_unit_m;
    // Per frame: (observed id, point) and its covariance, in file order.
    type FramePoints = (Vec<(String, [f64; 3])>, Vec<[[f64; 3]; 3]>);
    let mut by_frame: BTreeMap<usize, FramePoints> = BTreeMap::new();
    for r in rows {
        let p = rig
            .triangulate(r.pair.left, r.pair.right, pc)
            .with_context(|| {
                format!(
                    "{}: frame {}, landmark `{}`",
                    cycle.observations.display(),
                    r.frame,
                    r.pair.id
                )
            })?;
        let e = by_frame.entry(r.frame).or_default();
        e.0.push((r.pair.id, p.xyz.map(|v| v * s)));
        e.1.push(p.cov.map(|row| row.map(|v| v * s * s)));
    }
    for (frame, (points, _)) in &by_frame {
        let mut extent = 0.0f64;
        for (i, a) in points.iter().enumerate() {
            for b in &points[i + 1..] {
                extent = extent.max((Vector3::from(a.1) - Vector3::from(b.1)).norm());
            }
        }
        if points.len() >= 2 && !LANDMARK_EXTENT_M.contains(&extent) {
            let unit = if s == 1.0 { "m" } else { "mm" };
            let hint = deform::limits::unit_slip(extent, LANDMARK_EXTENT_M, "m")
                .map(|h| {
                    let other = if extent > *LANDMARK_EXTENT_M.end() { "mm" } else { "m" };
                    format!(" ({h}: the calibration's lengths look like {other}; set calibration_units = \"{other}\" / --calibration-units {other})")
                })
                .unwrap_or_default();
            bail!(
                "{}: the landmarks of frame {frame} triangulated with {} (calibration units {unit}) span {} m; an ear's landmarks span {}–{} m{hint}",
                cycle.observations.display(),
                cycle.calibration.display(),
                deform::limits::short(extent),
                LANDMARK_EXTENT_M.start(),
                LANDMARK_EXTENT_M.end()
            );
        }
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

/// Reads the calibration and the observations and triangulates every point with its
/// covariance (isotropic pixel noise `pixel_sigma_px`), in metres.
pub fn triangulate_observations(cycle: &Cycle, pixel_sigma_px: f64) -> Result<Observations> {
    let rig = read_rig(cycle)?;
    let rows = read_tracks(cycle)?.rows;
    if rows.is_empty() {
        bail!("{}: no observations", cycle.observations.display());
    }
    rig.check_pixels(
        &cycle.observations,
        rows.iter().map(|r| (Some(r.frame), r.pair.clone())),
    )?;
    triangulate_rows(
        cycle,
        &rig,
        rows,
        &PixelCovariance::isotropic(pixel_sigma_px),
    )
}

/// The frame numbers in an observations file (cheap: no triangulation), for planning.
pub fn observed_frames(cycle: &Cycle) -> Result<Vec<usize>> {
    let rows = read_tracks(cycle)?.rows;
    let mut frames: Vec<usize> = rows.iter().map(|r| r.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    if frames.is_empty() {
        bail!("{}: no observations", cycle.observations.display());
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

/// The observations checked against the calibration (every pixel inside its image,
/// the triangulated landmarks of plausible size for the calibration's unit), their
/// frame numbers, sorted, and the tracks as read.
pub fn check_observations(cycle: &Cycle, rig: &Rig) -> Result<(Vec<usize>, Tracks)> {
    let tracks = read_tracks(cycle)?;
    if tracks.rows.is_empty() {
        bail!(
            "{}: no observations (expected rows frame,id,xl,yl,xr,yr, a DLTdv xypts.csv or a DeepLabCut folder){}",
            cycle.observations.display(),
            if tracks.dropped_total() > 0 {
                format!("; {}", tracks_summary(&cycle.observations, &tracks))
            } else {
                String::new()
            }
        );
    }
    rig.check_pixels(
        &cycle.observations,
        tracks.rows.iter().map(|r| (Some(r.frame), r.pair.clone())),
    )?;
    triangulate_rows(cycle, rig, tracks.rows.clone(), &PixelCovariance::default())?;
    let mut frames: Vec<usize> = tracks.rows.iter().map(|r| r.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    Ok((frames, tracks))
}

/// `[fit]` against this cycle's data: the reference frame is observed and sees at
/// least three landmarks of the correspondence table; a given antitragus height lies
/// within the CT's solid part.
pub fn check_fit_against_data(
    fit: &super::config::FitSection,
    cycle: &Cycle,
    volume: &Volume,
    frames: &[usize],
    correspondence: &HashMap<String, usize>,
) -> Result<()> {
    let r = fit.reference_frame;
    if !frames.contains(&r) {
        bail!(
            "fit.reference_frame = {r}: {} has no observations of frame {r}; expected one of its frames {}–{} (the most upright one)",
            cycle.observations.display(),
            frames[0],
            frames[frames.len() - 1]
        );
    }
    let rows = read_tracks(cycle)?.rows;
    let mapped = rows
        .iter()
        .filter(|row| row.frame == r && correspondence.contains_key(&row.pair.id))
        .count();
    if mapped < 3 {
        bail!(
            "fit.reference_frame = {r}: frame {r} of {} sees {mapped} landmarks listed in {}; the registration needs at least 3",
            cycle.observations.display(),
            cycle.correspondence.display()
        );
    }
    if let super::config::Antitragus::HeightMm(h) = fit.antitragus_top_mm {
        let (lo, hi) = volume
            .solid_bounding_box()
            .context("the CT volume has no solid voxels")?;
        let (z0, z1) = (lo[2] * 1e3, hi[2] * 1e3);
        if !(h > z0 && h < z1) {
            let hint = [1e3, 1e-3]
                .into_iter()
                .map(|f| h * f)
                .find(|v| *v > z0 && *v < z1)
                .map(|v| format!(" (did you mean {} mm?)", deform::limits::short(v)))
                .unwrap_or_default();
            bail!(
                "fit.antitragus_top_mm = {h}: the ear in {} spans z = {z0:.2}–{z1:.2} mm (CT frame); expected a height inside it{hint}",
                cycle.ct.display()
            );
        }
    }
    Ok(())
}

/// The ground truth opens and matches the cycle: `/nodes_m` of shape [T, n, 3] with a
/// row for every observed frame and one node per mesh node of the CT, and a declared
/// size within the memory budget.
pub fn check_truth(path: &Path, frames: &[usize], mesh_nodes: usize) -> Result<()> {
    let file = deform::hdf5_file::open(path)
        .map_err(|e| anyhow::anyhow!("{}: not a readable HDF5 file ({e})", path.display()))?;
    let ds = file.dataset("nodes_m").map_err(|_| {
        anyhow::anyhow!(
            "{}: dataset /nodes_m missing (expected [instants, nodes, 3] true node positions, m)",
            path.display()
        )
    })?;
    // The run reads the whole dataset (`read_truth_nodes`): its declared size must fit.
    let shape =
        deform::limits::MemoryBudget::default().check_dataset::<f64>(path, "/nodes_m", &ds)?;
    let last = frames.last().copied().unwrap_or(0);
    if shape.len() != 3 || shape[2] != 3 || shape[0] <= last || shape[1] != mesh_nodes {
        bail!(
            "{}: /nodes_m has shape {shape:?}; expected [T ≥ {}, {mesh_nodes}, 3] (every observed frame, one row per mesh node of the CT)",
            path.display(),
            last + 1
        );
    }
    Ok(())
}
