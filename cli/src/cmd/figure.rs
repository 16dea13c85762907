//! `pinna figure KIND --data FILE.json --out PREFIX`: one figure from a JSON file of the
//! matching data struct (`figures::data`), written as `PREFIX.png` and `PREFIX.svg`.
//!
//! Kinds and their data: `theta` (ThetaSelectionData), `theta-noise` (NoiseRuleData),
//! `curvature` (CurvatureData),
//! `beampattern` (BeampatternMapData), `contours` (ContourPanelsData), `sensitivity`
//! (SensitivityData), `overlap` (OverlapData), `ecdf` (EcdfPanelsData), `shapes`
//! (ShapesData). `report` takes a page file, `{"page": CyclePage, "figures": [{"path",
//! "caption"}]}` (`figures::report`; the key `summary` is read as `page`, its name
//! before issue 18: it was never a cycle's `summary.json`), and writes `PREFIX.html`
//! and `PREFIX.json` (the page as read).

use crate::figures::{self, CyclePage, FigureFiles, FigureRef};
use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Kind {
    /// θ selection: RMS and normalised smoothness vs θ (thesis Fig. 4.3).
    Theta,
    /// θ by a noise-model rule: landmark RMS vs θ against the stereo noise level.
    ThetaNoise,
    /// Curvature histogram and surface coloured by curvature (Fig. 4.2).
    Curvature,
    /// Beampattern map with −3 dB mainlobe and sidelobe contours (Fig. 6.1).
    Beampattern,
    /// −6 dB contours of all frequencies, one panel per instant (Fig. 6.8).
    Contours,
    /// Total sensitivity of mainlobe and sidelobes over the cycle (Fig. 6.6).
    Sensitivity,
    /// Mainlobe vs sidelobe mean-overlap histograms with the KS result (Fig. 6.7).
    Overlap,
    /// Empirical CDFs of two overlap samples per panel with their KS result (batch report).
    Ecdf,
    /// Fitted shapes over the cycle (Fig. 4.4).
    Shapes,
    /// Self-contained HTML report + its page JSON.
    Report,
}

/// Arguments of `pinna figure`.
#[derive(Parser)]
#[command(
    after_help = "Example:\n  pinna figure beampattern --data map70k.json --out out/map70k\n  \
                        (writes out/map70k.png and out/map70k.svg)"
)]
pub struct Args {
    /// Which figure.
    #[arg(value_enum)]
    kind: Kind,
    /// JSON file holding the figure's data struct.
    #[arg(long)]
    data: PathBuf,
    /// Output prefix: PREFIX.png and PREFIX.svg (PREFIX.html and PREFIX.json for `report`).
    #[arg(long)]
    out: PathBuf,
    /// Print the written paths as JSON.
    #[arg(long)]
    json: bool,
}

/// The page file of `pinna figure report`.
#[derive(Deserialize)]
struct ReportInput {
    #[serde(alias = "summary")]
    page: CyclePage,
    #[serde(default)]
    figures: Vec<FigureRef>,
}

fn read<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text =
        deform::limits::read_text(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: expected the JSON of {what}", path.display()))
}

/// Runs `pinna figure`.
pub fn run(args: Args) -> Result<()> {
    let p = &args.out;
    let d = &args.data;
    let files: Vec<PathBuf> = match args.kind {
        Kind::Report => {
            let input: ReportInput = read(d, "{page, figures}")?;
            let html = figures::with_ext(p, "html");
            let json = figures::with_ext(p, "json");
            figures::write_report(&input.page, &input.figures, &html)?;
            figures::write_page(&input.page, &json)?;
            vec![html, json]
        }
        kind => {
            let FigureFiles { png, svg } = match kind {
                Kind::Theta => figures::theta_selection(&read(d, "ThetaSelectionData")?, p),
                Kind::ThetaNoise => figures::noise_rule(&read(d, "NoiseRuleData")?, p),
                Kind::Curvature => figures::curvature_figure(&read(d, "CurvatureData")?, p),
                Kind::Beampattern => figures::beampattern_map(&read(d, "BeampatternMapData")?, p),
                Kind::Contours => figures::contour_panels(&read(d, "ContourPanelsData")?, p),
                Kind::Sensitivity => figures::sensitivity_cycle(&read(d, "SensitivityData")?, p),
                Kind::Overlap => figures::overlap_histograms(&read(d, "OverlapData")?, p),
                Kind::Ecdf => figures::ecdf_panels(&read(d, "EcdfPanelsData")?, p),
                Kind::Shapes => figures::shapes_cycle(&read(d, "ShapesData")?, p),
                Kind::Report => unreachable!("handled above"),
            }
            .with_context(|| format!("drawing {kind:?} from {}", d.display()))?;
            vec![png, svg]
        }
    };
    if args.json {
        let list: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
        println!("{}", serde_json::json!({ "files": list }));
    } else {
        for f in &files {
            println!("{}", f.display());
        }
    }
    Ok(())
}
