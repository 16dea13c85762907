//! `pinna fit-truth`: fit every ground-truth instant of a phantom from its true
//! landmark displacements (issue 3) and score the fit against the true node positions.
//!
//! Reads `DIR/ct.h5` (volume → hex mesh), `DIR/ct_landmarks.csv` (landmark elements and
//! CT positions) and `DIR/truth.h5` (`/nodes_m`, `/landmarks_m`, both `[T, ·, 3]`).
//! For each instant t: D = true landmark positions − CT landmark positions, the
//! landmark-space fit at each θ (S = I), U = Φg, and the errors against the true node
//! displacements (`deform::fit::truth::TrueLandmarkFit`, scored as `pinna fit` scores).

use anyhow::{bail, Context, Result};
use deform::fit::truth::{TrueLandmarkFit, TruthScore};
use deform::fit::Workspace;
use deform::mesh::HexMesh;
use std::path::{Path, PathBuf};

/// Fit each ground-truth instant of a phantom from its true landmark displacements.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  pinna fit-truth --phantom phantom --theta 1 --theta 100 --json"
)]
pub struct Args {
    /// Phantom folder written by `pinna phantom`.
    #[arg(long)]
    pub phantom: PathBuf,
    /// Scaled penalty weight θ (eq. 3.26); repeat for a sweep.
    #[arg(long, required = true)]
    pub theta: Vec<f64>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(serde::Serialize)]
struct Frame {
    frame: usize,
    #[serde(flatten)]
    score: TruthScore,
}

/// A row of `ct_landmarks.csv` (extra columns ignored).
#[derive(serde::Deserialize)]
struct LandmarkRow {
    element: usize,
    x_m: f64,
    y_m: f64,
    z_m: f64,
}

/// The landmark elements and CT positions of `ct_landmarks.csv` ([`pinna_util::csv`]).
fn read_landmark_elements(path: &Path) -> Result<(Vec<usize>, Vec<[f64; 3]>)> {
    use pinna_util::csv::{Header, Table};
    let text =
        deform::limits::read_text(path).with_context(|| format!("reading {}", path.display()))?;
    let expected = "element,x_m,y_m,z_m";
    let table = Table::parse(path, &text, Header::Exact, expected)?;
    let columns = ["element", "x_m", "y_m", "z_m"];
    table.require(&columns, expected)?;
    Ok(table
        .rows::<LandmarkRow>(&columns)?
        .into_iter()
        .map(|r| (r.value.element, [r.value.x_m, r.value.y_m, r.value.z_m]))
        .unzip())
}

fn read_t_n_3(file: &hdf5::File, path: &Path, name: &str, n: usize) -> Result<(usize, Vec<f64>)> {
    let ds = file
        .dataset(name)
        .with_context(|| format!("{}: dataset /{name} missing", path.display()))?;
    let shape = deform::limits::MemoryBudget::default().check_dataset::<f64>(
        path,
        &format!("/{name}"),
        &ds,
    )?;
    if shape.len() != 3 || shape[1] != n || shape[2] != 3 {
        bail!(
            "{}: /{name} has shape {shape:?}, expected [T, {n}, 3]",
            path.display()
        );
    }
    let data: Vec<f64> = ds
        .read_raw()
        .with_context(|| format!("{}: reading /{name}", path.display()))?;
    Ok((shape[0], data))
}

pub fn run(args: Args) -> Result<()> {
    for &t in &args.theta {
        if !(t.is_finite() && t > 0.0) {
            bail!("--theta: expected positive finite values, got {t}");
        }
    }
    let dir = &args.phantom;
    let ct = dir.join("ct.h5");
    let volume = deform::volume_io::hdf5_volume::read(&ct, None)
        .with_context(|| format!("reading {}", ct.display()))?;
    let mesh = HexMesh::from_volume(&volume)?;
    let (elements, ct_pos) = read_landmark_elements(&dir.join("ct_landmarks.csv"))?;
    let truth_path = dir.join("truth.h5");
    let truth = deform::hdf5_file::open(&truth_path)
        .with_context(|| format!("opening {}", truth_path.display()))?;
    let n = mesh.node_count();
    let l = elements.len();
    let (t_nodes, nodes_m) = read_t_n_3(&truth, &truth_path, "nodes_m", n)?;
    let (t_lm, landmarks_m) = read_t_n_3(&truth, &truth_path, "landmarks_m", l)?;
    if t_nodes != t_lm {
        bail!(
            "{}: /nodes_m has {t_nodes} instants but /landmarks_m {t_lm}",
            truth_path.display()
        );
    }

    let fit = TrueLandmarkFit::new(&mesh, &elements, ct_pos)?;
    let build_s = fit.build_seconds;
    let points =
        |v: &[f64]| -> Vec<[f64; 3]> { v.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect() };
    let mut frames = Vec::new();
    let mut ws = Workspace::default();
    let mut u = Vec::new();
    for t in 0..t_nodes {
        let true_landmarks = points(&landmarks_m[t * l * 3..(t + 1) * l * 3]);
        let true_nodes = points(&nodes_m[t * n * 3..(t + 1) * n * 3]);
        for s in fit.score(
            &mesh,
            &true_landmarks,
            &true_nodes,
            &args.theta,
            &mut ws,
            &mut u,
        )? {
            frames.push(Frame { frame: t, score: s });
        }
    }
    if args.json {
        let out = serde_json::json!({
            "phantom": dir,
            "nodes": n,
            "elements": mesh.element_count(),
            "landmarks": l,
            "theta_scale": fit.theta_scale(),
            "build_s": build_s,
            "frames": frames,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{}: {} nodes, {} landmarks; landmark-space build {:.1} s; Θ = θ · {:.4e}",
            dir.display(),
            n,
            l,
            build_s,
            fit.theta_scale()
        );
        println!(
            "{:>5} {:>10} {:>16} {:>14} {:>14}",
            "frame", "theta", "rms_landmarks_m", "truth_rms_m", "truth_max_m"
        );
        for f in &frames {
            println!(
                "{:>5} {:>10.3e} {:>16.4e} {:>14.4e} {:>14.4e}",
                f.frame,
                f.score.theta,
                f.score.rms_landmarks_m,
                f.score.truth_rms_m,
                f.score.truth_max_m
            );
        }
    }
    Ok(())
}
