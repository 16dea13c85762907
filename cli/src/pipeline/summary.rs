//! `summary.json`: one cycle's results, and the one type, [`Summary`], that writes and
//! reads it (`serde_json::from_str::<Summary>`; issue 18 item 4). `collect` builds it; `report.html`'s page
//! ([`Summary::report_page`]), `pinna cycle --json` / `pinna demo --json` and each cycle
//! of `batch_summary.json` are made from it.
//!
//! The file holds only numbers that are functions of the inputs and settings (no
//! timings, no paths of temporary folders), so a resumed or sharded run writes the same
//! bytes as an uninterrupted one. It is written through a `serde_json::Value`
//! ([`Summary::to_value`]), as the `json!` it replaces was: keys are sorted at every
//! level (serde_json's map without `preserve_order`), whatever the declaration order
//! of the settings types; a non-finite number is written as `null`, and read back as
//! NaN where the field is a plain number ([`InstantSummary::sidelobe_overlap`]) or as
//! `None` where it is optional.
//!
//! `ks` says what entered the KS test of mainlobe vs sidelobe mean overlaps (thesis
//! 6.1–6.2, `lobes::sample`): [`KsSummary`]; with fewer than 2 selected shapes
//! `statistic`, `pvalue` and `method` are null and `reason` says why. `settings` records
//! the `[fit]`, `[acoustics]` and `[lobes]` settings used, as the config types serialise
//! them; `acoustic_resolution` what the convergence tables say of the acoustic
//! resolution ([`ResolutionCheck`]; absent in summaries written before 2026-12-18).

use super::acoustic::ResolutionCheck;
use super::collect::mean;
use super::config::{Acoustics, FitSection, GridResolution, LobeSettings};
use crate::figures::report::{CyclePage, InstantRow};
use crate::figures::Ks;
use anyhow::Result;
use serde::{Deserialize, Deserializer, Serialize};
use std::path::Path;

/// One cycle's `summary.json` (module doc).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Summary {
    /// One row per fitted instant, in frame order (skipped frames have none).
    pub instants: Vec<InstantSummary>,
    /// The KS test of mainlobe vs sidelobe mean overlaps and what entered it.
    pub ks: KsSummary,
    /// Frames the fit skipped, with why.
    pub skipped_frames: Vec<SkippedFrame>,
    /// The job's frequencies, Hz, increasing.
    pub frequencies_hz: Vec<f64>,
    /// The settings the cycle ran with.
    pub settings: Settings,
    /// The acoustic resolution against the convergence tables; `None` in summaries
    /// written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acoustic_resolution: Option<ResolutionCheck>,
}

/// One row of `summary.json`: one fitted instant (stable interface, issue 7).
/// Sensitivities and overlaps are means over the frequencies (thesis 6.1).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct InstantSummary {
    /// Frame number of the instant.
    pub instant: usize,
    /// The chosen scaled penalty weight θ (eq. 3.26), dimensionless.
    #[serde(deserialize_with = "null_as_nan")]
    pub theta: f64,
    /// RMS distance of the fitted landmarks to the observed ones, m.
    #[serde(deserialize_with = "null_as_nan")]
    pub rms_landmarks_m: f64,
    /// Normalised smoothness at the chosen θ, dimensionless.
    #[serde(deserialize_with = "null_as_nan")]
    pub smoothness: f64,
    /// Landmarks observed in the frame.
    pub landmarks_seen: usize,
    /// Mean total sensitivity of the mainlobe (eq. 6.1), sr.
    #[serde(deserialize_with = "null_as_nan")]
    pub mainlobe_sensitivity: f64,
    /// Mean total sensitivity of the sidelobes (eq. 6.1), sr.
    #[serde(deserialize_with = "null_as_nan")]
    pub sidelobe_sensitivity: f64,
    /// Mean overlap of the mainlobes of adjacent frequencies, in [0, 1].
    #[serde(deserialize_with = "null_as_nan")]
    pub mainlobe_overlap: f64,
    /// Mean overlap of the dominant sidelobes of adjacent frequencies, in [0, 1]; NaN
    /// (JSON null) when no frequency has a sidelobe.
    #[serde(deserialize_with = "null_as_nan")]
    pub sidelobe_overlap: f64,
    /// Peak direction per frequency, [azimuth, elevation] degrees.
    pub mainlobe_direction_deg: Vec<[f64; 2]>,
    /// Mean sidelobe total sensitivity ≥ `lobes.strong_ratio` × the mainlobe's.
    pub strong_sidelobes: bool,
    /// With a ground truth: RMS distance of the fitted nodes to the true ones, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_rms_m: Option<f64>,
    /// With a ground truth: largest distance of a fitted node to its true position, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_max_m: Option<f64>,
    /// With a ground truth: the θ of the sweep closest to the truth, dimensionless.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_theta: Option<f64>,
    /// With a ground truth: the truth RMS at `best_theta`, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_truth_rms_m: Option<f64>,
}

impl InstantSummary {
    /// What the KS selection needs of this shape (`lobes::sample`).
    pub fn overlaps(&self) -> lobes::sample::ShapeOverlaps {
        lobes::sample::ShapeOverlaps {
            mainlobe: self.mainlobe_overlap,
            sidelobe: self
                .sidelobe_overlap
                .is_finite()
                .then_some(self.sidelobe_overlap),
            strong_sidelobes: self.strong_sidelobes,
        }
    }
}

/// A frame the fit skipped.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct SkippedFrame {
    pub frame: usize,
    /// Why (e.g. fewer than 3 landmarks seen).
    pub reason: String,
}

/// The settings a cycle ran with, as the config types serialise them.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Settings {
    /// `[fit]` (its θ rule and antitragus as serde tags them: `"Auto"`, `{"Fixed": θ}`).
    #[serde(deserialize_with = "FitSection::from_record")]
    pub fit: FitSection,
    /// `[acoustics]` in SI units (the memory budget is not recorded: 0 when read).
    pub acoustics: Acoustics,
    /// `[lobes]` after validation.
    pub lobes: LobeSettings,
}

/// How a shape is named in a KS sample: a cycle's by its instant, a batch's as
/// `individual/cycle/instant`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq)]
#[serde(untagged)]
pub enum ShapeName {
    Instant(usize),
    Path(String),
}

impl std::fmt::Display for ShapeName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ShapeName::Instant(i) => write!(f, "{i}"),
            ShapeName::Path(s) => f.write_str(s),
        }
    }
}

/// The `ks` of `summary.json` and of each group of `batch_summary.json`: the two-sample
/// KS test of mainlobe vs sidelobe mean overlaps on the shapes `[lobes].ks_sample`
/// selects (thesis 6.1–6.2, `lobes::sample`), and what entered it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct KsSummary {
    /// D = sup |F_ML − F_SL| of the two empirical CDFs, in [0, 1]; `None` (null) without
    /// a test.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` without a test.
    pub pvalue: Option<f64>,
    /// How the p-value was computed (`exact` or `asymp`); `None` without a test.
    #[serde(deserialize_with = "option_from_name")]
    pub method: Option<lobes::ks::KsMethod>,
    /// Why there is no test; `None` with one.
    pub reason: Option<String>,
    /// `[lobes].ks_sample`: which shapes may enter.
    #[serde(deserialize_with = "super::config::from_name")]
    pub sample: lobes::sample::KsSelection,
    /// The same, in words, with the settings.
    pub criterion: String,
    /// Shapes considered (all fitted instants).
    pub candidates: usize,
    /// Shapes in the test (each gives one mainlobe and one sidelobe mean overlap).
    pub shapes_in_sample: usize,
    /// Mainlobe overlaps in the test.
    pub mainlobe_n: usize,
    /// Sidelobe overlaps in the test.
    pub sidelobe_n: usize,
    /// The shapes in the test.
    pub shapes: Vec<ShapeName>,
    /// Selected shapes left out for an undefined sidelobe overlap.
    pub undefined_sidelobe: Vec<ShapeName>,
}

impl KsSummary {
    /// One sentence: which shapes entered the test and how many, or why there is none.
    pub fn describe(&self) -> String {
        let names: Vec<String> = self.shapes.iter().map(ShapeName::to_string).collect();
        let list = match self.shapes.first() {
            Some(ShapeName::Instant(_)) => format!("instants {}", names.join(", ")),
            _ => names.join(", "),
        };
        let left_out = if self.undefined_sidelobe.is_empty() {
            String::new()
        } else {
            format!(
                "; {} more left out, their sidelobe overlap undefined",
                self.undefined_sidelobe.len()
            )
        };
        match &self.reason {
            None => format!(
                "KS test on the {n} {c} of {t} shapes ({list}): {n} mainlobe and {n} sidelobe mean overlaps{left_out}.",
                n = self.shapes_in_sample,
                c = self.criterion,
                t = self.candidates,
            ),
            Some(r) => format!(
                "No KS test: {r} (KS sample: {}){left_out}.",
                self.criterion
            ),
        }
    }
}

impl Summary {
    /// The file's JSON: keys sorted at every level, non-finite numbers as null.
    pub fn to_value(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("a summary serialises: its map keys are strings")
    }

    /// Writes `summary.json` (pretty JSON of [`Self::to_value`]), atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::output::write_json_atomic(path, &self.to_value())
    }

    /// What `report.html` shows of the summary, besides its figures: the per-instant
    /// table, the KS test with the sentence saying what entered it, mean overlaps, the
    /// acoustic resolution, and under the title the resolution warning.
    pub fn report_page(&self, title: &str) -> CyclePage {
        let rows = &self.instants;
        let ml: Vec<f64> = rows.iter().map(|r| r.mainlobe_overlap).collect();
        let sl: Vec<f64> = rows
            .iter()
            .map(|r| r.sidelobe_overlap)
            .filter(|v| v.is_finite())
            .collect();
        let mut statistics = std::collections::BTreeMap::new();
        statistics.insert("mean mainlobe overlap (all shapes)".to_string(), mean(&ml));
        statistics.insert(
            "mean sidelobe overlap (shapes with a sidelobe)".to_string(),
            mean(&sl),
        );
        statistics.insert(
            "KS sample size (shapes per sample)".to_string(),
            self.ks.shapes_in_sample as f64,
        );
        let truth: Vec<f64> = rows.iter().filter_map(|r| r.truth_rms_m).collect();
        if !truth.is_empty() {
            statistics.insert(
                "truth RMS, mean over instants (mm)".to_string(),
                1e3 * mean(&truth),
            );
        }
        match self.settings.acoustics.resolution {
            GridResolution::NodesPerWavelength(ppw) => {
                statistics.insert("acoustic grid nodes per wavelength".to_string(), ppw)
            }
            GridResolution::NodesPerWavelengthCapped {
                nodes_per_wavelength,
                max_spacing_m,
            } => {
                statistics.insert(
                    "acoustic grid nodes per wavelength".to_string(),
                    nodes_per_wavelength,
                );
                statistics.insert(
                    "acoustic grid spacing at most (mm)".to_string(),
                    max_spacing_m * 1e3,
                )
            }
            GridResolution::Spacing(h) => {
                statistics.insert("acoustic grid spacing (mm)".to_string(), h * 1e3)
            }
        };
        CyclePage {
            notes: super::collect::resolution_notes(&self.settings.acoustics),
            instants: rows
                .iter()
                .map(|r| InstantRow {
                    instant: r.instant,
                    theta: r.theta,
                    rms_landmarks_m: r.rms_landmarks_m,
                    mainlobe_sensitivity: Some(r.mainlobe_sensitivity),
                    sidelobe_sensitivity: Some(r.sidelobe_sensitivity),
                    mainlobe_overlap: Some(r.mainlobe_overlap),
                    sidelobe_overlap: r.sidelobe_overlap.is_finite().then_some(r.sidelobe_overlap),
                    smoothness: Some(r.smoothness),
                })
                .collect(),
            ks: Ks {
                statistic: self.ks.statistic.unwrap_or(f64::NAN),
                pvalue: self.ks.pvalue.unwrap_or(f64::NAN),
            },
            ks_sample: Some(self.ks.describe()),
            statistics,
            title: Some(title.to_string()),
        }
    }
}

/// A number written as `null` (serde_json writes NaN so) reads back as NaN.
fn null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`super::config::from_name`] of an optional name.
fn option_from_name<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    Option::<String>::deserialize(d)?
        .map(|s| s.parse().map_err(serde::de::Error::custom))
        .transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::collect::ks_report;
    use crate::pipeline::config::{Antitragus, ThetaRule};

    /// `summary.json` of `pinna demo --voxel-mm 0.4 --ppw 4 --instants 3 --dir-step 15
    /// --freqs 60000,80000`, as the pipeline wrote it (before `Summary` existed).
    const DEMO: &str = include_str!("../../tests/data/demo_summary.json");

    fn written(s: &Summary) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.json");
        s.write(&path).unwrap();
        std::fs::read_to_string(path).unwrap()
    }

    /// A file the pipeline wrote reads back into `Summary` and writes the same bytes.
    #[test]
    fn pipeline_summary_round_trips_byte_for_byte() {
        let s: Summary = serde_json::from_str(DEMO).unwrap();
        assert!(!s.instants.is_empty());
        assert!(s.acoustic_resolution.is_some());
        assert_eq!(written(&s), DEMO);
    }

    /// A skipped frame, no KS test (null statistic, a reason), an undefined sidelobe
    /// overlap (NaN, written as null), a fixed θ, an antitragus height and one grid
    /// spacing: written, read and written again, the same bytes.
    #[test]
    fn skipped_frame_and_no_ks_test_round_trip() {
        let settings = LobeSettings::default();
        let shape = lobes::sample::ShapeOverlaps {
            mainlobe: 0.8,
            sidelobe: None,
            strong_sidelobes: true,
        };
        let ks = ks_report(&[shape], &[ShapeName::Instant(1)], &settings).unwrap();
        let mut fit = FitSection {
            theta: ThetaRule::Fixed(12.5),
            antitragus_top_mm: Antitragus::HeightMm(4.25),
            ..FitSection::default()
        };
        let acoustics = Acoustics {
            frequencies_hz: vec![6e4, 8e4],
            resolution: GridResolution::Spacing(2.5e-4),
            margin_m: Some(2e-3),
            direction_step_deg: 15.0,
            boundary: "staircase".into(),
            memory_bytes: 0,
        };
        let row = InstantSummary {
            instant: 1,
            theta: 12.5,
            rms_landmarks_m: 1.25e-4,
            smoothness: 0.3,
            landmarks_seen: 9,
            mainlobe_sensitivity: 0.7,
            sidelobe_sensitivity: 0.0,
            mainlobe_overlap: 0.8,
            sidelobe_overlap: f64::NAN,
            mainlobe_direction_deg: vec![[10.0, -5.0], [12.5, -5.0]],
            strong_sidelobes: true,
            truth_rms_m: Some(1e-4),
            truth_max_m: None,
            best_theta: None,
            best_truth_rms_m: None,
        };
        let mut s = Summary {
            instants: vec![row],
            ks: ks.summary(),
            skipped_frames: vec![SkippedFrame {
                frame: 0,
                reason: "2 landmarks seen; the fit needs at least 3".into(),
            }],
            frequencies_hz: acoustics.frequencies_hz.clone(),
            settings: Settings {
                fit: fit.clone(),
                acoustics: acoustics.clone(),
                lobes: settings,
            },
            acoustic_resolution: Some(super::super::acoustic::job_resolution_check(&acoustics)),
        };
        for theta in [ThetaRule::Fixed(12.5), ThetaRule::Upre, ThetaRule::Auto] {
            fit.theta = theta;
            s.settings.fit = fit.clone();
            let text = written(&s);
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert!(v["ks"]["statistic"].is_null() && v["ks"]["reason"].is_string());
            assert!(v["instants"][0]["sidelobe_overlap"].is_null());
            let back: Summary = serde_json::from_str(&text).unwrap();
            assert_eq!(written(&back), text);
            assert!(back.instants[0].sidelobe_overlap.is_nan());
            assert_eq!(back.settings.fit, fit);
            assert_eq!(back.settings.acoustics, acoustics);
            assert_eq!(back.settings.lobes, settings);
            assert_eq!(back.ks, s.ks);
            assert_eq!(back.skipped_frames, s.skipped_frames);
        }
        assert!(s.ks.describe().starts_with("No KS test: "));
    }

    /// A file written before `acoustic_resolution` and some `[fit]` keys were recorded,
    /// without a ground truth, still reads (`None`, the defaults).
    #[test]
    fn old_summary_without_optional_fields_reads() {
        let mut v: serde_json::Value = serde_json::from_str(DEMO).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("acoustic_resolution").unwrap();
        let fit = o["settings"]["fit"].as_object_mut().unwrap();
        fit.remove("joint_alpha").unwrap();
        for row in o["instants"].as_array_mut().unwrap() {
            let row = row.as_object_mut().unwrap();
            for key in [
                "truth_rms_m",
                "truth_max_m",
                "best_theta",
                "best_truth_rms_m",
            ] {
                row.remove(key);
            }
        }
        let s: Summary = serde_json::from_value(v.clone()).unwrap();
        assert!(s.acoustic_resolution.is_none());
        assert!(s.instants.iter().all(|r| r.truth_rms_m.is_none()));
        assert_eq!(
            s.settings.fit.joint_alpha,
            FitSection::default().joint_alpha
        );
        // the rest as it was: what is absent stays absent on writing
        let mut back = s.to_value();
        back["settings"]["fit"]
            .as_object_mut()
            .unwrap()
            .remove("joint_alpha");
        assert_eq!(back, v);
    }

    /// The report page is made of the summary: one row per instant, the KS sentence,
    /// the mean overlaps and the resolution warning under the title.
    #[test]
    fn report_page_is_derived_from_the_summary() {
        let s: Summary = serde_json::from_str(DEMO).unwrap();
        let page = s.report_page("t");
        assert_eq!(page.title.as_deref(), Some("t"));
        assert_eq!(page.instants.len(), s.instants.len());
        assert_eq!(page.ks_sample, Some(s.ks.describe()));
        assert_eq!(
            page.statistics["KS sample size (shapes per sample)"],
            s.ks.shapes_in_sample as f64
        );
        assert_eq!(
            page.notes,
            super::super::collect::resolution_notes(&s.settings.acoustics)
        );
        assert!(page.notes[0].starts_with("warning: 4 nodes/λ"));
    }
}
