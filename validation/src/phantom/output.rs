//! Writing a phantom to a folder.
//!
//! | file | content |
//! | --- | --- |
//! | `ct.h5` | the CT volume (`/volume`, uint8 labels; see `deform::volume_io::hdf5_volume`) |
//! | `mesh.vtk` | its hex mesh (legacy VTK, ParaView/meshio) |
//! | `calibration.json` | the stereo calibration (`image_size`, `left{K,dist}`, `right{K,dist}`, `R`, `T`) |
//! | `observations.csv` | `frame,id,xl,yl,xr,yr`: one row per landmark seen in both views |
//! | `correspondence.csv` | `ct_id,observed_id` |
//! | `ct_landmarks.csv` | `ct_id,x_m,y_m,z_m,element,voxels` as the CT extraction finds them |
//! | `truth.h5` | ground truth, datasets below |
//! | `phantom.json` | parameters, counts, the ear-canal point and the antitragus height |
//!
//! `truth.h5`: `/amplitude` [T]; `/nodes_m` [T, n, 3] true node positions (mesh node
//! numbering of `HexMesh::from_volume` on `ct.h5`); `/landmarks_m` [T, l, 3] true CT
//! landmark positions by CT id; `/ear_canal_m` [T, 3]; `/head_rotation` [T, 3, 3] and
//! `/head_translation_m` [T, 3] (world = R·(p − target) + target + t, target =
//! `rig_target_m` attribute); `/max_edge_strain` [T]; `/tip_displacement_m` [T];
//! `/elements` [m, 8] u64. All in the CT frame, metres.
//!
//! Every file is first written into a hidden staging folder inside the output folder
//! and renamed into place only when all of them are complete.

use super::{Phantom, PhantomError};
use deform::volume_io::hdf5_volume;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paths written, by role.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PhantomFiles {
    /// CT volume (HDF5).
    pub ct: PathBuf,
    /// Hex mesh (VTK).
    pub mesh: PathBuf,
    /// Stereo calibration (JSON).
    pub calibration: PathBuf,
    /// Landmark observations (CSV).
    pub observations: PathBuf,
    /// CT ↔ observed id table (CSV).
    pub correspondence: PathBuf,
    /// CT landmarks (CSV).
    pub ct_landmarks: PathBuf,
    /// Ground truth (HDF5).
    pub truth: PathBuf,
    /// Metadata (JSON).
    pub metadata: PathBuf,
}

fn werr(path: &Path, e: impl std::fmt::Display) -> PhantomError {
    PhantomError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// What `phantom.json` holds (and `pinna phantom --json` prints): the parameters, the
/// lattice, what the phantom is made of, and where its ear is. Lengths in metres.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PhantomSummary {
    pub params: super::PhantomParams,
    pub cycle: super::CycleParams,
    /// Voxels along x, y, z.
    pub dims: [usize; 3],
    pub voxel_size_m: f64,
    pub origin_m: [f64; 3],
    #[serde(flatten)]
    pub counts: PhantomCounts,
    pub ear_canal_m: [f64; 3],
    pub antitragus_top_m: f64,
    /// The point the stereo rig looks at, which the head motion turns about.
    pub rig_target_m: [f64; 3],
    /// Largest edge strain of the true motion over the cycle.
    pub max_edge_strain: f64,
    pub max_tip_displacement_m: f64,
}

/// How many of each thing the phantom has.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct PhantomCounts {
    /// Tissue voxels, the landmark dots' included.
    pub tissue_voxels: usize,
    pub landmark_voxels: usize,
    pub landmarks: usize,
    pub nodes: usize,
    pub elements: usize,
    /// Landmark observations (rows of `observations.csv`) over the cycle.
    pub observations: usize,
}

impl PhantomSummary {
    pub fn of(ph: &Phantom) -> Self {
        let counts = ph.volume.label_counts();
        let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
        PhantomSummary {
            params: ph.params.clone(),
            cycle: ph.cycle.clone(),
            dims: ph.volume.dims,
            voxel_size_m: ph.volume.voxel_size_m,
            origin_m: ph.volume.origin_m,
            counts: PhantomCounts {
                tissue_voxels: counts[1] + counts[2],
                landmark_voxels: counts[2],
                landmarks: ph.ct_landmarks.len(),
                nodes: ph.mesh.node_count(),
                elements: ph.mesh.element_count(),
                observations: ph.observations.len(),
            },
            ear_canal_m: ph.params.shape.ear_canal(),
            antitragus_top_m: ph.params.shape.antitragus_top_m,
            rig_target_m: [0.0, 0.0, 0.5 * ph.params.shape.length_m],
            max_edge_strain: max(&ph.truth.max_edge_strain),
            max_tip_displacement_m: max(&ph.truth.tip_displacement_m),
        }
    }
}

/// Writes the phantom into `dir` (created if needed).
pub fn write(phantom: &Phantom, dir: &Path) -> Result<PhantomFiles, PhantomError> {
    std::fs::create_dir_all(dir).map_err(|e| werr(dir, e))?;
    // The staging folder is removed when `stage` is dropped, on success and on error.
    let stage = tempfile::Builder::new()
        .prefix(".staging-")
        .tempdir_in(dir)
        .map_err(|e| werr(dir, e))?;
    let names = write_into(phantom, stage.path())?;
    for name in &names {
        std::fs::rename(stage.path().join(name), dir.join(name))
            .map_err(|e| werr(&dir.join(name), e))?;
    }
    let p = |n: &str| dir.join(n);
    Ok(PhantomFiles {
        ct: p("ct.h5"),
        mesh: p("mesh.vtk"),
        calibration: p("calibration.json"),
        observations: p("observations.csv"),
        correspondence: p("correspondence.csv"),
        ct_landmarks: p("ct_landmarks.csv"),
        truth: p("truth.h5"),
        metadata: p("phantom.json"),
    })
}

fn write_into(ph: &Phantom, dir: &Path) -> Result<Vec<&'static str>, PhantomError> {
    hdf5_volume::write(&dir.join("ct.h5"), &ph.volume)?;
    deform::mesh_io::MeshView::new(&ph.mesh.nodes, &ph.mesh.elements, None)?
        .write_vtk(&dir.join("mesh.vtk"))?;
    let cal = dir.join("calibration.json");
    std::fs::write(&cal, ph.rig.calibration.to_json()).map_err(|e| werr(&cal, e))?;

    let mut obs = String::from("frame,id,xl,yl,xr,yr\n");
    for o in &ph.observations {
        let _ = writeln!(
            obs,
            "{},{},{:.6},{:.6},{:.6},{:.6}",
            o.frame, o.observed_id, o.left_px[0], o.left_px[1], o.right_px[0], o.right_px[1]
        );
    }
    let p = dir.join("observations.csv");
    std::fs::write(&p, obs).map_err(|e| werr(&p, e))?;

    let mut corr = String::from("ct_id,observed_id\n");
    for (ct, obs_id) in ph.observed_id.iter().enumerate() {
        let _ = writeln!(corr, "{ct},{obs_id}");
    }
    let p = dir.join("correspondence.csv");
    std::fs::write(&p, corr).map_err(|e| werr(&p, e))?;

    let mut lms = String::from("ct_id,x_m,y_m,z_m,element,voxels\n");
    for l in &ph.ct_landmarks {
        let c = l.centroid_m;
        let _ = writeln!(
            lms,
            "{},{:.9e},{:.9e},{:.9e},{},{}",
            l.id, c[0], c[1], c[2], l.element, l.voxel_count
        );
    }
    let p = dir.join("ct_landmarks.csv");
    std::fs::write(&p, lms).map_err(|e| werr(&p, e))?;

    write_truth(ph, &dir.join("truth.h5"))?;

    let meta = PhantomSummary::of(ph);
    let p = dir.join("phantom.json");
    let json = serde_json::to_string_pretty(&meta).map_err(|e| werr(&p, e))?;
    std::fs::write(&p, json).map_err(|e| werr(&p, e))?;
    Ok(vec![
        "ct.h5",
        "mesh.vtk",
        "calibration.json",
        "observations.csv",
        "correspondence.csv",
        "ct_landmarks.csv",
        "truth.h5",
        "phantom.json",
    ])
}

fn write_truth(ph: &Phantom, path: &Path) -> Result<(), PhantomError> {
    let e = |err: hdf5::Error| werr(path, err);
    let file = deform::hdf5_file::create(path).map_err(e)?;
    let t = ph.truth.amplitude.len();
    let flat3 =
        |rows: &[Vec<[f64; 3]>]| -> Vec<f64> { rows.iter().flatten().flatten().copied().collect() };
    let put = |name: &str, shape: Vec<usize>, data: Vec<f64>| -> Result<(), PhantomError> {
        let arr = ndarray::ArrayD::from_shape_vec(shape, data).map_err(|x| werr(path, x))?;
        file.new_dataset_builder()
            .with_data(&arr)
            .create(name)
            .map_err(e)?;
        Ok(())
    };
    let n = ph.mesh.node_count();
    let l = ph.ct_landmarks.len();
    put("amplitude", vec![t], ph.truth.amplitude.clone())?;
    put("nodes_m", vec![t, n, 3], flat3(&ph.truth.nodes_m))?;
    put("landmarks_m", vec![t, l, 3], flat3(&ph.truth.landmarks_m))?;
    put(
        "ear_canal_m",
        vec![t, 3],
        ph.truth.ear_canal_m.iter().flatten().copied().collect(),
    )?;
    put(
        "head_rotation",
        vec![t, 3, 3],
        ph.truth
            .head_rotation
            .iter()
            .flatten()
            .flatten()
            .copied()
            .collect(),
    )?;
    put(
        "head_translation_m",
        vec![t, 3],
        ph.truth
            .head_translation_m
            .iter()
            .flatten()
            .copied()
            .collect(),
    )?;
    put("max_edge_strain", vec![t], ph.truth.max_edge_strain.clone())?;
    put(
        "tip_displacement_m",
        vec![t],
        ph.truth.tip_displacement_m.clone(),
    )?;
    let elements = ndarray::Array2::from_shape_fn((ph.mesh.element_count(), 8), |(i, a)| {
        ph.mesh.elements[i][a] as u64
    });
    file.new_dataset_builder()
        .with_data(&elements)
        .create("elements")
        .map_err(e)?;
    file.new_attr::<f64>()
        .shape(3)
        .create("rig_target_m")
        .and_then(|a| a.write_raw(&[0.0, 0.0, 0.5 * ph.params.shape.length_m]))
        .map_err(e)?;
    Ok(())
}

/// Reads the true node positions of one instant from `truth.h5` (`[n][3]`, metres);
/// `/nodes_m`'s declared size is checked against the memory budget first.
pub fn read_truth_nodes(path: &Path, instant: usize) -> Result<Vec<[f64; 3]>, PhantomError> {
    let e = |err: hdf5::Error| werr(path, err);
    let file = deform::hdf5_file::open(path).map_err(e)?;
    let ds = file
        .dataset("nodes_m")
        .map_err(|_| werr(path, "dataset /nodes_m missing"))?;
    // The declared size against the memory budget before the whole dataset is read.
    let shape =
        deform::limits::MemoryBudget::default().check_dataset::<f64>(path, "/nodes_m", &ds)?;
    if shape.len() != 3 || shape[2] != 3 || instant >= shape[0] {
        return Err(werr(
            path,
            format!("/nodes_m has shape {shape:?}; instant {instant} requested"),
        ));
    }
    let all: Vec<f64> = ds.read_raw().map_err(e)?;
    let n = shape[1];
    Ok((0..n)
        .map(|i| {
            let o = (instant * n + i) * 3;
            [all[o], all[o + 1], all[o + 2]]
        })
        .collect())
}
