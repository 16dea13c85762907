//! `pinna lobes BEAMPATTERN... --out DIR [--json]`: mainlobe, sidelobes, dominant
//! sidelobe, total sensitivities and adjacent-frequency beam overlaps of each beampattern
//! (`lobes` crate, thesis 6.1), and over several the KS test of mainlobe vs sidelobe mean
//! overlaps (6.2).
//!
//! BEAMPATTERN is a SOFA file (`.sofa`, as `acoustics::sofa::write_sofa` writes it) or a
//! plain HDF5 beampattern (`.h5`/`.hdf5`). Its directions must be the cell centres of a
//! full-sphere azimuth/elevation grid or of a HEALPix grid (NESTED), in any order; the
//! gain is |u∞|. Solid angles are reported as sums over whole cells (`*_solid_angle_sr`,
//! the regions' own measure, also used for overlaps) and with the contour resolved inside
//! the boundary cells (`*_solid_angle_refined_sr`, see `lobes::lobe`). With one BEAMPATTERN
//! it writes `DIR/lobes.json` (the summary; also printed with `--json`) and
//! `DIR/regions.csv` (`frequency_index,cell,azimuth_deg,elevation_deg,region`, region ∈
//! mainlobe | sidelobe | dominant_sidelobe; a dominant-sidelobe cell is listed twice, as
//! sidelobe and as dominant_sidelobe), both atomically. A single-frequency pattern needs
//! `--no-overlaps` (overlaps compare adjacent frequencies). The dominant-sidelobe overlaps
//! are null when two adjacent frequencies both have no sidelobe above the floor.
//!
//! `--directivity amplitude|power` chooses D of the total sensitivities T (thesis eq.
//! 6.1: "T = ∫ D(θ, φ, f) dΩ" over the mainlobe ML and the sidelobes SL): the normalised
//! amplitude |p| (default) or power |p|²; the regions are the same in both.
//! `--strong-ratio R` (default 3, thesis: "an average total sensitivity across frequency
//! three times greater than that of the mainlobe") sets `strong_sidelobes`: mean T_SL ≥
//! R × mean T_ML, in the chosen directivity. That flag is what selects a beampattern for
//! the thesis's KS test of mainlobe vs sidelobe overlaps.
//!
//! With several BEAMPATTERNs each file's `lobes.json` and `regions.csv` go to
//! `DIR/<file stem>/` (two inputs with the same stem are refused), and `DIR/ks.json`
//! holds the thesis's two-sample KS test (6.1–6.2: "only beampatterns with strong
//! sidelobes were selected"; "p < 0.1%, two-sample Kolmogorov-Smirnov test") of the
//! files' `mainlobe_mean_overlap` against their `sidelobe_mean_overlap`, by the same code
//! as `pinna cycle` / `pinna batch` (`pipeline::collect::ks_report`, `lobes::sample`):
//! the `ks` object of `summary.json` (`pipeline::summary::KsSummary`, files named by file
//! name) plus `description` (the sentence saying what entered) and `left_out` (each file
//! not in the samples, with `reason` `not_strong` or `no_sidelobe` and its `why` in
//! words). `--ks-sample strong_sidelobes|with_sidelobe` (default `strong_sidelobes`, the
//! thesis; the `[lobes] ks_sample` key) chooses the files. With fewer than 2 selected
//! files `statistic`, `pvalue` and `method` are null, `reason` says why and so does
//! stderr; that is not an error. `--json` prints `{"files": [each lobes.json], "ks":
//! ks.json}`. The KS needs the overlaps, so several files with `--no-overlaps` are
//! refused. Every file is read and analysed before anything is written.

use crate::output::{write_bytes_atomic, write_json_atomic};
use crate::pipeline::collect::ks_report;
use crate::pipeline::config::LobeSettings;
use crate::pipeline::summary::{KsSummary, ShapeName};
use anyhow::{bail, Context, Result};
use clap::Parser;
use lobes::grid::Grid;
use lobes::lobe::{analyse, LobeParams};
use lobes::sample::{Exclusion, KsSelection, ShapeOverlaps};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `pinna lobes`.
#[derive(Parser)]
pub struct Args {
    /// Beampattern files (.sofa, .h5, .hdf5); with several, also the KS test over them.
    #[arg(required = true)]
    beampatterns: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Mainlobe contour below the global maximum, dB.
    #[arg(long, default_value_t = 3.0)]
    mainlobe_db: f64,
    /// Sidelobe-region floor below the global maximum, dB.
    #[arg(long, default_value_t = 15.0)]
    floor_db: f64,
    /// Dominant-sidelobe contour below its own maximum, dB.
    #[arg(long, default_value_t = 3.0)]
    sidelobe_db: f64,
    /// Skip the adjacent-frequency overlaps (needed for a single frequency; one file only).
    #[arg(long)]
    no_overlaps: bool,
    /// D of the total sensitivity (thesis eq. 6.1): amplitude (D = |p|) or power (D = |p|²).
    #[arg(long, default_value_t = lobes::lobe::Directivity::Amplitude)]
    directivity: lobes::lobe::Directivity,
    /// Strong sidelobes: mean T_SL ≥ this × mean T_ML (thesis: 3), in the chosen directivity.
    #[arg(long, default_value_t = 3.0)]
    strong_ratio: f64,
    /// Files of the KS test (several files): strong_sidelobes (the thesis) or with_sidelobe.
    #[arg(long, default_value_t = KsSelection::StrongSidelobes)]
    ks_sample: KsSelection,
}

#[derive(Serialize)]
struct Summary {
    file: String,
    grid: String,
    directions: usize,
    params: LobeParams,
    frequencies: Vec<FreqSummary>,
    mean_mainlobe_sensitivity_sr: f64,
    mean_sidelobe_sensitivity_sr: f64,
    strong_sidelobes: bool,
    mainlobe_overlaps: Option<Vec<f64>>,
    mainlobe_mean_overlap: Option<f64>,
    sidelobe_overlaps: Option<Vec<f64>>,
    sidelobe_mean_overlap: Option<f64>,
}

#[derive(Serialize)]
struct FreqSummary {
    frequency_hz: f64,
    mainlobe_azimuth_deg: f64,
    mainlobe_elevation_deg: f64,
    mainlobe_solid_angle_sr: f64,
    mainlobe_solid_angle_refined_sr: f64,
    mainlobe_sensitivity_sr: f64,
    sidelobe_solid_angle_sr: f64,
    sidelobe_sensitivity_sr: f64,
    dominant_sidelobe: Option<Dominant>,
}

#[derive(Serialize)]
struct Dominant {
    azimuth_deg: f64,
    elevation_deg: f64,
    gain_db: f64,
    solid_angle_sr: f64,
    solid_angle_refined_sr: f64,
}

/// One file's analysis, ready to write: its summary, that as JSON, and `regions.csv`.
struct FileResult {
    summary: Summary,
    json: String,
    regions: String,
}

impl FileResult {
    /// What the KS selection needs of this file (`lobes::sample`); overlaps are present
    /// whenever there is more than one file (`--no-overlaps` is refused then).
    fn overlaps(&self) -> ShapeOverlaps {
        ShapeOverlaps {
            mainlobe: self.summary.mainlobe_mean_overlap.unwrap_or(f64::NAN),
            sidelobe: self.summary.sidelobe_mean_overlap,
            strong_sidelobes: self.summary.strong_sidelobes,
        }
    }

    /// Writes `lobes.json` and `regions.csv` into `dir`, atomically.
    fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_bytes_atomic(&dir.join("lobes.json"), self.json.as_bytes())?;
        write_bytes_atomic(&dir.join("regions.csv"), self.regions.as_bytes())
    }
}

/// `ks.json`: the `ks` of `summary.json` over the files, with the sentence saying what
/// entered and every file left out with why.
#[derive(Serialize)]
struct KsFile {
    #[serde(flatten)]
    ks: KsSummary,
    /// [`KsSummary::describe`].
    description: String,
    /// Files in neither sample, in input order.
    left_out: Vec<LeftOut>,
}

#[derive(Serialize)]
struct LeftOut {
    file: String,
    reason: Exclusion,
    why: &'static str,
}

/// Runs `pinna lobes`.
pub fn run(args: Args) -> Result<()> {
    // Validate everything before computing.
    let params = LobeParams {
        mainlobe_drop_db: args.mainlobe_db,
        sidelobe_floor_db: args.floor_db,
        sidelobe_drop_db: args.sidelobe_db,
        strong_ratio: args.strong_ratio,
        directivity: args.directivity,
    };
    for (flag, v) in [
        ("--mainlobe-db", args.mainlobe_db),
        ("--floor-db", args.floor_db),
        ("--sidelobe-db", args.sidelobe_db),
        ("--strong-ratio", args.strong_ratio),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{flag} {v}: expected a finite positive number");
        }
    }
    let several = args.beampatterns.len() > 1;
    let stems = if several {
        if args.no_overlaps {
            bail!(
                "--no-overlaps with {} beampatterns: the KS test over several files compares their mean overlaps; analyse a single-frequency file on its own",
                args.beampatterns.len()
            );
        }
        distinct_stems(&args.beampatterns)?
    } else {
        Vec::new()
    };
    // Every file is analysed before anything is written: no partial output.
    let results = args
        .beampatterns
        .iter()
        .map(|p| analyse_file(p, &params, args.no_overlaps))
        .collect::<Result<Vec<_>>>()?;
    if !several {
        let r = &results[0];
        r.write(&args.out)?;
        if args.json {
            println!("{}", r.json);
        } else {
            print_file(&r.summary, &args.out);
        }
        return Ok(());
    }
    let settings = LobeSettings {
        params,
        ks_sample: args.ks_sample,
    };
    let shapes: Vec<ShapeOverlaps> = results.iter().map(FileResult::overlaps).collect();
    let names: Vec<String> = args.beampatterns.iter().map(|p| file_name(p)).collect();
    let shape_names: Vec<ShapeName> = names.iter().cloned().map(ShapeName::Path).collect();
    let report = ks_report(&shapes, &shape_names, &settings)?;
    let ks = KsFile {
        ks: report.summary(),
        description: report.describe(),
        left_out: shapes
            .iter()
            .zip(&names)
            .filter_map(|(s, name)| {
                settings.ks_sample.excludes(s).map(|reason| LeftOut {
                    file: name.clone(),
                    reason,
                    why: reason.describe(),
                })
            })
            .collect(),
    };
    let ks_value = serde_json::to_value(&ks)?;
    for (r, stem) in results.iter().zip(&stems) {
        r.write(&args.out.join(stem))?;
    }
    write_json_atomic(&args.out.join("ks.json"), &ks_value)?;
    if let Some(reason) = &report.reason {
        eprintln!("pinna lobes: no KS test: {reason} ({})", report.criterion);
    }
    if args.json {
        let files: Vec<&Summary> = results.iter().map(|r| &r.summary).collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({"files": files, "ks": ks_value}))?
        );
    } else {
        for (r, stem) in results.iter().zip(&stems) {
            print_file(&r.summary, &args.out.join(stem));
        }
        if let Some(k) = &report.result {
            println!(
                "KS mainlobe vs sidelobe overlap: D = {:.3}, p = {:.3e}",
                k.statistic, k.pvalue
            );
        }
        println!("{}", ks.description);
        for l in &ks.left_out {
            println!("  left out: {} ({})", l.file, l.why);
        }
        println!("wrote {}", args.out.join("ks.json").display());
    }
    Ok(())
}

/// The file's name as `ks.json` lists it.
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The output subfolder of each file, its stem; two files with one stem are refused.
fn distinct_stems(paths: &[PathBuf]) -> Result<Vec<String>> {
    let mut seen: std::collections::HashMap<String, &Path> = std::collections::HashMap::new();
    let mut stems = Vec::with_capacity(paths.len());
    for p in paths {
        let Some(stem) = p.file_stem().map(|s| s.to_string_lossy().into_owned()) else {
            bail!("{}: no file name; expected a beampattern file", p.display());
        };
        if let Some(first) = seen.insert(stem.clone(), p) {
            bail!(
                "{} and {}: the same file stem '{stem}'; each beampattern's results go to --out/<stem>/, so the stems must differ",
                first.display(),
                p.display()
            );
        }
        stems.push(stem);
    }
    Ok(stems)
}

/// Reads and analyses one beampattern (module doc).
fn analyse_file(path: &Path, params: &LobeParams, no_overlaps: bool) -> Result<FileResult> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    // No dataset is read whose declared size exceeds the memory budget.
    let budget = deform::limits::MemoryBudget::default().bytes;
    let bp = match ext.as_str() {
        "sofa" => acoustics::sofa::read_sofa(path, budget)?,
        "h5" | "hdf5" => acoustics::sofa::read_hdf5(path, budget)?,
        _ => bail!(
            "{}: unknown beampattern format '.{ext}'; expected .sofa, .h5 or .hdf5",
            path.display()
        ),
    };
    let nf = bp.frequencies_hz.len();
    if nf < 2 && !no_overlaps {
        bail!(
            "{}: {nf} frequency; beam overlaps need at least 2 adjacent frequencies (pass --no-overlaps to skip them)",
            path.display()
        );
    }
    let (grid, perm) = Grid::from_directions(&bp.directions_rad, 1e-7)
        .with_context(|| format!("{}: directions", path.display()))?;
    let g = grid.as_dyn();
    let n = g.len();
    let mut gains = vec![0.0; n * nf];
    for f in 0..nf {
        for (d, &cell) in perm.iter().enumerate() {
            gains[f * n + cell] = bp.values[f * n + d].norm();
        }
    }
    let an =
        analyse(g, &gains, nf, params).with_context(|| format!("{}: lobes", path.display()))?;
    let w = g.solid_angles();
    let (mo, mm, so, sm) = if no_overlaps {
        (None, None, None, None)
    } else {
        let (mo, mm) = an.mainlobe_overlaps(&w)?;
        // Undefined (null) when two adjacent frequencies both lack a sidelobe.
        let (so, sm) = match an.sidelobe_overlaps(&w) {
            Ok((so, sm)) => (Some(so), Some(sm)),
            Err(lobes::LobesError::EmptyRegion { .. }) => (None, None),
            Err(e) => return Err(e.into()),
        };
        (Some(mo), Some(mm), so, sm)
    };
    let mut regions = String::from("frequency_index,cell,azimuth_deg,elevation_deg,region\n");
    let mut freqs = Vec::with_capacity(nf);
    for (f, l) in an.per_frequency.iter().enumerate() {
        let c = g.centre(l.peak_cell);
        let mut put = |cells: &[usize], name: &str| {
            for &i in cells {
                let d = g.centre(i);
                let _ = writeln!(
                    regions,
                    "{f},{i},{:.6},{:.6},{name}",
                    d.az.to_degrees(),
                    d.el.to_degrees()
                );
            }
        };
        put(l.mainlobe.cells(), "mainlobe");
        put(l.sidelobes.cells(), "sidelobe");
        if let Some(d) = &l.dominant {
            put(d.region.cells(), "dominant_sidelobe");
        }
        freqs.push(FreqSummary {
            frequency_hz: bp.frequencies_hz[f],
            mainlobe_azimuth_deg: c.az.to_degrees(),
            mainlobe_elevation_deg: c.el.to_degrees(),
            mainlobe_solid_angle_sr: l.mainlobe_solid_angle,
            mainlobe_solid_angle_refined_sr: l.mainlobe_solid_angle_refined,
            mainlobe_sensitivity_sr: l.mainlobe_sensitivity,
            sidelobe_solid_angle_sr: l.sidelobe_solid_angle,
            sidelobe_sensitivity_sr: l.sidelobe_sensitivity,
            dominant_sidelobe: l.dominant.as_ref().map(|d| {
                let c = g.centre(d.peak_cell);
                Dominant {
                    azimuth_deg: c.az.to_degrees(),
                    elevation_deg: c.el.to_degrees(),
                    gain_db: 20.0 * d.peak_gain.log10(),
                    solid_angle_sr: d.solid_angle,
                    solid_angle_refined_sr: d.solid_angle_refined,
                }
            }),
        });
    }
    let summary = Summary {
        file: path.display().to_string(),
        grid: g.describe(),
        directions: n,
        params: *params,
        frequencies: freqs,
        mean_mainlobe_sensitivity_sr: an.mean_mainlobe_sensitivity,
        mean_sidelobe_sensitivity_sr: an.mean_sidelobe_sensitivity,
        strong_sidelobes: an.strong_sidelobes,
        mainlobe_overlaps: mo,
        mainlobe_mean_overlap: mm,
        sidelobe_overlaps: so,
        sidelobe_mean_overlap: sm,
    };
    let json = serde_json::to_string_pretty(&summary)?;
    Ok(FileResult {
        summary,
        json,
        regions,
    })
}

/// The table `pinna lobes` prints of one file, and where its files went.
fn print_file(summary: &Summary, dir: &Path) {
    let nf = summary.frequencies.len();
    println!("{} ({}, {} frequencies)", summary.file, summary.grid, nf);
    println!("freq_kHz  ML_az  ML_el  ML_sr   T_ML    SL_sr   T_SL    dominant(az, el, dB, sr)");
    for f in &summary.frequencies {
        let dom = f
            .dominant_sidelobe
            .as_ref()
            .map(|d| {
                format!(
                    "{:.1}, {:.1}, {:.1}, {:.4}",
                    d.azimuth_deg, d.elevation_deg, d.gain_db, d.solid_angle_sr
                )
            })
            .unwrap_or_else(|| "none".into());
        println!(
            "{:8.2} {:6.1} {:6.1} {:7.4} {:7.4} {:7.4} {:7.4}  {dom}",
            f.frequency_hz / 1e3,
            f.mainlobe_azimuth_deg,
            f.mainlobe_elevation_deg,
            f.mainlobe_solid_angle_sr,
            f.mainlobe_sensitivity_sr,
            f.sidelobe_solid_angle_sr,
            f.sidelobe_sensitivity_sr
        );
    }
    println!(
        "mean T_ML {:.4} sr, mean T_SL {:.4} sr (D = {}), strong sidelobes (T_SL ≥ {} × T_ML): {}",
        summary.mean_mainlobe_sensitivity_sr,
        summary.mean_sidelobe_sensitivity_sr,
        summary.params.directivity,
        summary.params.strong_ratio,
        summary.strong_sidelobes
    );
    if let Some(m) = summary.mainlobe_mean_overlap {
        match summary.sidelobe_mean_overlap {
            Some(s) => println!("mean overlap: mainlobe {m:.4}, dominant sidelobe {s:.4}"),
            None => println!(
                "mean overlap: mainlobe {m:.4}, dominant sidelobe undefined (no sidelobes)"
            ),
        }
    }
    println!("wrote {}/lobes.json and regions.csv", dir.display());
}
