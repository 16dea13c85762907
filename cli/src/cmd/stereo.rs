//! `pinna stereo triangulate`: landmark pixels of a calibrated stereo pair → 3-D points
//! in the left camera frame (metres) with their 3×3 covariances (issue 4, thesis
//! eq. 3.46–3.48). Numerics live in `deform::stereo`.

use anyhow::{Context, Result};
use deform::stereo::{read_pixel_pairs, PixelCovariance, Rig};
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: StereoCommand,
}

#[derive(clap::Subcommand)]
pub enum StereoCommand {
    /// Triangulate landmark pixel pairs (CSV columns id,xl,yl,xr,yr).
    Triangulate(TriangulateArgs),
}

#[derive(clap::Args)]
pub struct TriangulateArgs {
    /// Stereo calibration: JSON (image_size, left{K,dist}, right{K,dist}, R, T), or
    /// easyWand/DLTdv DLT coefficients (CSV: 11 rows, one column per camera).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The two DLT cameras (columns, numbered from 1) that triangulate, left first.
    #[arg(long, default_value = "1,2")]
    pub cameras: deform::stereo::CameraPair,
    /// Landmark pixels (CSV with header id,xl,yl,xr,yr; original image pixels).
    #[arg(long)]
    pub pixels: PathBuf,
    /// Pixel standard deviation (isotropic, both images), pixels.
    #[arg(long, default_value_t = 1.0)]
    pub pixel_sigma: f64,
    /// Print JSON `{"points":[{"id","xyz","cov"}]}` instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct PointOut {
    id: String,
    xyz: [f64; 3],
    cov: [[f64; 3]; 3],
}

#[derive(Serialize)]
struct Output {
    points: Vec<PointOut>,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        StereoCommand::Triangulate(a) => triangulate(a),
    }
}

fn triangulate(a: TriangulateArgs) -> Result<()> {
    if !(a.pixel_sigma.is_finite() && a.pixel_sigma >= 0.0) {
        anyhow::bail!(
            "--pixel-sigma must be a finite number ≥ 0, got {}",
            a.pixel_sigma
        );
    }
    let rig = Rig::read_pair(&a.calibration, a.cameras)?;
    let pairs = read_pixel_pairs(&a.pixels)?;
    rig.check_pixels(&a.pixels, pairs.iter().map(|p| (None, p.clone())))?;
    let pc = PixelCovariance::isotropic(a.pixel_sigma);
    let points = pairs
        .iter()
        .map(|p| {
            rig.triangulate(p.left, p.right, &pc)
                .with_context(|| format!("{}: landmark {}", a.pixels.display(), p.id))
        })
        .collect::<Result<Vec<_>>>()?;
    let out = Output {
        points: pairs
            .iter()
            .zip(&points)
            .map(|(p, t)| PointOut {
                id: p.id.clone(),
                xyz: t.xyz,
                cov: t.cov,
            })
            .collect(),
    };
    let mut text = String::new();
    if a.json {
        text.push_str(&serde_json::to_string(&out)?);
        text.push('\n');
    } else {
        use std::fmt::Write as _;
        writeln!(
            text,
            "{:>8} {:>12} {:>12} {:>12} {:>10} {:>10} {:>10}",
            "id", "X [mm]", "Y [mm]", "Z [mm]", "σX [µm]", "σY [µm]", "σZ [µm]"
        )?;
        for p in &out.points {
            writeln!(
                text,
                "{:>8} {:>12.4} {:>12.4} {:>12.4} {:>10.2} {:>10.2} {:>10.2}",
                p.id,
                p.xyz[0] * 1e3,
                p.xyz[1] * 1e3,
                p.xyz[2] * 1e3,
                p.cov[0][0].sqrt() * 1e6,
                p.cov[1][1].sqrt() * 1e6,
                p.cov[2][2].sqrt() * 1e6
            )?;
        }
        writeln!(text, "{} points, {}", out.points.len(), rig.frame())?;
    }
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // A closed pipe (`| head`) is not an error of this command.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        r => r.context("writing to stdout")?,
    }
    Ok(())
}
