//! From finished task records to results: one SOFA file per instant, lobes, sensitivities
//! and adjacent-frequency overlaps (thesis 6.1, with `[lobes]`: directivity and
//! strong-sidelobe ratio), the KS test of mainlobe vs sidelobe mean overlaps (6.2) on the
//! shapes `lobes.ks_sample` selects (default: the strong-sidelobe shapes, as the thesis;
//! `lobes::sample`), `summary.json`, and optionally every figure and `report.html`.
//!
//! `summary.json` is a [`Summary`] (its fields, units and byte format: `pipeline::summary`);
//! `report.html` shows [`Summary::report_page`]. Timings go to `timings.json`, not the
//! summary, so a resumed or sharded run writes the same summary bytes.

use super::acoustic::{direction_grid, SolveRecord};
use super::config::{Job, LobeSettings};
use super::engine::{bp_id, bp_part_path, fit_id, shape_path, CycleKeys, Plan, TaskKind};
use super::fitting::FitRecord;
use super::store::{Digests, TaskStore};
use super::summary::{InstantSummary, KsSummary, Settings, ShapeName, SkippedFrame, Summary};
use crate::figures::data::{
    AzElGridSpec, BeampatternMapData, ContourPanel, ContourPanelsData, CurvatureData, FrequencyMap,
    Ks, OverlapData, SensitivityData, SensitivitySeries, ShapeInstant, ShapesData, SurfaceMesh,
    ThetaSelectionData,
};
use crate::figures::report::FigureRef;
use crate::output::write_json_atomic as write_json;
use anyhow::{Context, Result};
use lobes::grid::{AzElGrid, SphericalGrid};
use std::path::Path;

/// Everything collected for one cycle.
pub struct CycleResult {
    /// The KS test and what entered it.
    pub ks: KsReport,
    /// What `summary.json` holds.
    pub summary: Summary,
}

/// The KS test of mainlobe vs sidelobe mean overlaps on the shapes `[lobes].ks_sample`
/// selects (thesis 6.1–6.2, `lobes::sample`), with what entered it.
#[derive(Clone, Debug)]
pub struct KsReport {
    pub samples: lobes::sample::KsSamples,
    /// The test, or `None` with fewer than `lobes::sample::KS_MIN_SHAPES` shapes.
    pub result: Option<lobes::ks::KsResult>,
    /// Why there is no test.
    pub reason: Option<String>,
    /// Which shapes may enter, in words, with the settings.
    pub criterion: String,
    /// Names of the shapes in both samples (instants, or `individual/cycle/instant`).
    pub names: Vec<ShapeName>,
    /// Names of the selected shapes left out for an undefined sidelobe overlap.
    pub undefined: Vec<ShapeName>,
}

/// Which shapes `settings` lets into the KS test, in words.
pub fn ks_criterion(settings: &LobeSettings) -> String {
    match settings.ks_sample {
        lobes::sample::KsSelection::StrongSidelobes => format!(
            "shapes with strong sidelobes (mean T_SL ≥ {} × mean T_ML, D = {})",
            settings.params.strong_ratio, settings.params.directivity
        ),
        lobes::sample::KsSelection::WithSidelobe => "shapes with a sidelobe".into(),
    }
}

/// Selects the KS shapes of `shapes` (named by `names`) and runs the test.
pub fn ks_report(
    shapes: &[lobes::sample::ShapeOverlaps],
    names: &[ShapeName],
    settings: &LobeSettings,
) -> Result<KsReport> {
    let samples = lobes::sample::select(shapes, settings.ks_sample);
    let (result, reason) = match samples.test()? {
        lobes::sample::KsOutcome::Tested(k) => (Some(k), None),
        lobes::sample::KsOutcome::NotTested { reason } => (None, Some(reason)),
    };
    Ok(KsReport {
        names: samples.shapes.iter().map(|&i| names[i].clone()).collect(),
        undefined: samples
            .undefined_sidelobe
            .iter()
            .map(|&i| names[i].clone())
            .collect(),
        samples,
        result,
        reason,
        criterion: ks_criterion(settings),
    })
}

impl KsReport {
    /// The `ks` of `summary.json` / `batch_summary.json` ([`KsSummary`]).
    pub fn summary(&self) -> KsSummary {
        KsSummary {
            statistic: self.result.map(|k| k.statistic),
            pvalue: self.result.map(|k| k.pvalue),
            method: self.result.map(|k| k.method),
            reason: self.reason.clone(),
            sample: self.samples.selection,
            criterion: self.criterion.clone(),
            candidates: self.samples.candidates,
            shapes_in_sample: self.samples.shapes.len(),
            mainlobe_n: self.samples.mainlobe.len(),
            sidelobe_n: self.samples.sidelobe.len(),
            shapes: self.names.clone(),
            undefined_sidelobe: self.undefined.clone(),
        }
    }

    /// One sentence: which shapes entered the test and how many, or why there is none
    /// ([`KsSummary::describe`]).
    pub fn describe(&self) -> String {
        self.summary().describe()
    }
}

/// Collects cycle `ci` of `job` with the `[lobes]` settings `settings`: writes
/// `beampatterns/frame_NN.sofa`, `theta_selection.json`, `summary.json`, `timings.json`,
/// and with `figures` the figures and `report.html`.
pub fn collect_cycle(
    job: &Job,
    plan: &Plan,
    ci: usize,
    settings: &LobeSettings,
    figures: Option<&str>,
) -> Result<CycleResult> {
    let cycle = &job.cycles[ci];
    let store = TaskStore::open(&cycle.out)?;
    let keys = CycleKeys::new(job, cycle, &mut Digests::default())?;
    let grid = direction_grid(&job.acoustics)?;
    let directions: Vec<[f64; 2]> = grid.centres().iter().map(|d| [d.az, d.el]).collect();
    let solid = grid.solid_angles();
    let freqs = &job.acoustics.frequencies_hz;
    let bp_dir = cycle.out.join("beampatterns");
    std::fs::create_dir_all(&bp_dir)?;

    let frames: Vec<usize> = plan
        .tasks
        .iter()
        .filter(|t| t.cycle == ci && t.kind == TaskKind::Fit)
        .map(|t| t.frame)
        .collect();
    let mut fitted: Vec<(FitRecord, Vec<f64>, lobes::lobe::LobeAnalysis)> = Vec::new();
    let mut skipped_frames = Vec::new();
    let mut timings = Vec::new();
    for &frame in &frames {
        let record: FitRecord =
            store
                .done(&fit_id(frame), &keys.fit(frame))
                .with_context(|| {
                    format!(
                        "{}: frame {frame} has not been fitted yet; run the tasks first",
                        cycle.out.display()
                    )
                })?;
        if let Some(why) = &record.skipped {
            skipped_frames.push(SkippedFrame {
                frame,
                reason: why.clone(),
            });
            continue;
        }
        let mut values = Vec::with_capacity(freqs.len() * directions.len());
        for &f in freqs {
            let solve: Option<SolveRecord> = store
                .done(&bp_id(frame, f), &keys.beampattern(job, frame, f))
                .with_context(|| {
                    format!(
                        "{}: frame {frame} at {:.1} kHz has not been solved yet; run the tasks first",
                        cycle.out.display(),
                        f / 1e3
                    )
                })?;
            if let Some(s) = solve {
                timings.push(serde_json::json!({"task": bp_id(frame, f), "seconds": s.seconds, "iterations": s.iterations, "unknowns": s.unknowns}));
            }
            let part = acoustics::sofa::read_hdf5(
                &bp_part_path(cycle, frame, f),
                deform::limits::MemoryBudget::default().bytes,
            )?;
            values.extend_from_slice(&part.values);
        }
        let bp = acoustics::beampattern::Beampattern {
            frequencies_hz: freqs.clone(),
            directions_rad: directions.clone(),
            values,
            source_m: record.source_m,
        };
        acoustics::sofa::write_sofa(
            &bp_dir.join(format!("frame_{frame:02}.sofa")),
            &bp,
            &acoustics::sofa::SofaMetadata::default(),
        )?;
        let gains: Vec<f64> = bp.values.iter().map(|v| v.norm()).collect();
        let analysis = lobes::lobe::analyse(&grid, &gains, freqs.len(), &settings.params)?;
        fitted.push((record, gains, analysis));
    }

    let mut rows = Vec::new();
    for (f, _, analysis) in &fitted {
        let (_, ml) = analysis.mainlobe_overlaps(&solid)?;
        let (_, sl) = analysis
            .sidelobe_overlaps(&solid)
            .unwrap_or((Vec::new(), f64::NAN));
        rows.push(InstantSummary {
            instant: f.frame,
            theta: f.theta,
            rms_landmarks_m: f.rms_landmarks_m,
            smoothness: f.smoothness,
            landmarks_seen: f.landmarks_seen,
            mainlobe_sensitivity: analysis.mean_mainlobe_sensitivity,
            sidelobe_sensitivity: analysis.mean_sidelobe_sensitivity,
            mainlobe_overlap: ml,
            sidelobe_overlap: sl,
            mainlobe_direction_deg: analysis
                .per_frequency
                .iter()
                .map(|l| {
                    let d = lobes::lobe::peak_direction(&grid, l);
                    [d.az.to_degrees(), d.el.to_degrees()]
                })
                .collect(),
            strong_sidelobes: analysis.strong_sidelobes,
            truth_rms_m: f.truth_rms_m,
            truth_max_m: f.truth_max_m,
            best_theta: f.best_theta,
            best_truth_rms_m: f.best_truth_rms_m,
        });
    }
    let shapes: Vec<lobes::sample::ShapeOverlaps> =
        rows.iter().map(InstantSummary::overlaps).collect();
    let names: Vec<ShapeName> = rows.iter().map(|r| ShapeName::Instant(r.instant)).collect();
    let ks = ks_report(&shapes, &names, settings)?;
    let curves: Vec<serde_json::Value> = fitted
        .iter()
        .map(
            |(f, _, _)| serde_json::json!({"instant": f.frame, "theta": f.theta, "curve": f.curve}),
        )
        .collect();
    write_json(&cycle.out.join("theta_selection.json"), &curves)?;
    let summary = Summary {
        instants: rows,
        ks: ks.summary(),
        skipped_frames,
        frequencies_hz: freqs.clone(),
        settings: Settings {
            fit: job.fit.clone(),
            acoustics: job.acoustics.clone(),
            lobes: *settings,
        },
        acoustic_resolution: Some(super::acoustic::job_resolution_check(&job.acoustics)),
    };
    summary.write(&cycle.out.join("summary.json"))?;
    write_json(&cycle.out.join("timings.json"), &timings)?;
    if let Some(title) = figures {
        let fig_dir = cycle.out.join("figures");
        std::fs::create_dir_all(&fig_dir)?;
        let model = super::inputs::load_model(&cycle.ct)?;
        let shapes: Vec<(usize, Vec<[f64; 3]>)> = fitted
            .iter()
            .map(|(f, _, _)| {
                let (h5, _) = shape_path(cycle, f.frame);
                Ok((f.frame, deform::mesh_io::read_mesh_hdf5(&h5)?.nodes))
            })
            .collect::<Result<_>>()?;
        let gains: Vec<Vec<f64>> = fitted.iter().map(|(_, g, _)| g.clone()).collect();
        let analyses: Vec<&lobes::lobe::LobeAnalysis> = fitted.iter().map(|(_, _, a)| a).collect();
        let records: Vec<&FitRecord> = fitted.iter().map(|(f, _, _)| f).collect();
        let figs = render_figures(
            &fig_dir,
            &model,
            &records,
            &shapes,
            &analyses,
            &gains,
            &grid,
            freqs,
            &summary.instants,
            &ks,
            job.fit.theta,
        )?;
        crate::figures::report::write_report(
            &summary.report_page(title),
            &figs,
            &cycle.out.join("report.html"),
        )?;
    }
    Ok(CycleResult { ks, summary })
}

/// Mean of `v` (NaN for none).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The notes at the top of a report: the same sentence `pinna cycle` prints on stderr,
/// validated or not, and the error the convergence tables give at this resolution
/// (issue 14, item 4).
pub fn resolution_notes(acoustics: &super::config::Acoustics) -> Vec<String> {
    vec![super::acoustic::resolution_warning(
        &super::acoustic::job_resolution_check(acoustics),
    )]
}

/// Normalised gain in dB (0 dB at the maximum of one frequency), floored at −60 dB.
fn gain_db(linear: &[f64]) -> Vec<f64> {
    let max = linear
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    linear
        .iter()
        .map(|g| (20.0 * (g / max).log10()).max(-60.0))
        .collect()
}

/// Renders every figure of a cycle; returns them with captions for the report.
#[allow(clippy::too_many_arguments)]
fn render_figures(
    dir: &Path,
    model: &super::inputs::Model,
    records: &[&FitRecord],
    shapes: &[(usize, Vec<[f64; 3]>)],
    analyses: &[&lobes::lobe::LobeAnalysis],
    gains: &[Vec<f64>],
    azel: &AzElGrid,
    freqs: &[f64],
    rows: &[InstantSummary],
    ks: &KsReport,
    rule: super::config::ThetaRule,
) -> Result<Vec<FigureRef>> {
    let mut figs = Vec::new();
    if records.is_empty() {
        return Ok(figs);
    }
    let mid = records.len() / 2;
    let n = azel.len();
    let grid = AzElGridSpec {
        n_az: azel.n_az(),
        n_el: azel.n_el(),
        az_start_deg: -180.0,
    };
    // θ selection of the middle instant (thesis Fig. 4.3).
    // The threshold rule shows its normalised curve; the noise rules their misfit
    // against the noise level (below); a fixed θ has no rule to show.
    let noise_rule = match rule {
        super::config::ThetaRule::Discrepancy => Some("discrepancy"),
        super::config::ThetaRule::Upre => Some("upre"),
        _ => None,
    };
    if let (Some(name), Some(c)) = (noise_rule, records[mid].curve.as_ref()) {
        let r = records[mid];
        let m = r.landmarks_seen as f64;
        let predicted_rms_m = if name == "upre" {
            c.predictive_risk_m2
                .iter()
                .map(|v| (v.max(0.0) / m).sqrt())
                .collect()
        } else {
            Vec::new()
        };
        let f = crate::figures::noise_rule(
            &crate::figures::NoiseRuleData {
                theta: c.thetas.clone(),
                rms_m: c.rms_landmarks_m.clone(),
                noise_rms_m: r.noise_rms_m,
                predicted_rms_m,
                rule: name.into(),
                // The rigid fit (θ = 0) is the sweep's left limit on the log axis.
                chosen_theta: if r.rigid { c.thetas[0] } else { r.theta },
                title: Some(format!("θ by the {name} rule, instant {}", r.frame)),
            },
            &dir.join("theta_selection"),
        )?;
        figs.push(FigureRef { path: f.png, caption: format!("θ selection at instant {} by the {name} rule: RMS to the landmarks against θ, the stereo noise RMS it is held to{}, and the chosen θ.", r.frame, if name == "upre" { ", the estimated RMS of the fitted landmarks to the true ones (minimised)" } else { "" }) });
    }
    if let Some(c) = records[mid]
        .curve
        .as_ref()
        .filter(|c| !c.normalised.is_empty())
    {
        let r = records[mid];
        let f = crate::figures::charts::theta_selection(
            &ThetaSelectionData {
                theta: c.thetas.clone(),
                rms_m: c.rms_landmarks_m.clone(),
                smoothness: c.normalised.clone(),
                fitted: c.fitted.clone(),
                threshold: c.threshold,
                chosen_theta: r.theta,
                title: Some(format!(
                    "θ selection, instant {} ({:.0} % rule)",
                    r.frame,
                    100.0 * c.threshold
                )),
            },
            &dir.join("theta_selection"),
        )?;
        figs.push(FigureRef { path: f.png, caption: format!("θ selection at instant {}: RMS landmark mismatch and normalised smoothness against θ, the degree-5 fit, the threshold and the chosen θ (thesis Fig. 4.3).", r.frame) });
    }
    // Curvature on the undeformed surface (Fig. 4.2).
    let surface = deform::surface::marching_surface(
        &model.volume,
        &deform::surface::MarchingParams::default(),
    )?;
    let curvature = deform::quality::curvature(&surface, deform::quality::Neighbourhood::Rings(3))?;
    let f = crate::figures::raster::curvature_figure(
        &CurvatureData {
            surface: SurfaceMesh {
                vertices: surface.vertices.clone(),
                triangles: surface.triangles.clone(),
            },
            curvature: curvature.k_max.clone(),
            bins: None,
            view: None,
            title: Some("Maximum principal curvature, undeformed ear (3-ring cubic fit)".into()),
        },
        &dir.join("curvature"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "Maximum principal curvature on the undeformed surface: histogram and the surface coloured by curvature (thesis Fig. 4.2).".into() });
    // Beampattern maps of the middle instant (Fig. 6.1).
    for (fi, &freq) in freqs.iter().enumerate() {
        let l = &analyses[mid].per_frequency[fi];
        let f = crate::figures::map::beampattern_map(
            &BeampatternMapData {
                grid,
                gain_db: gain_db(&gains[mid][fi * n..(fi + 1) * n]),
                mainlobe: (0..n).map(|i| l.mainlobe.contains(i)).collect(),
                sidelobe: (0..n).map(|i| l.sidelobes.contains(i)).collect(),
                frequency_hz: freq,
                floor_db: Some(-30.0),
                title: Some(format!(
                    "Beampattern, instant {}, {:.0} kHz",
                    records[mid].frame,
                    freq / 1e3
                )),
            },
            &dir.join(format!("beampattern_{:.0}kHz", freq / 1e3)),
        )?;
        figs.push(FigureRef { path: f.png, caption: format!("Beampattern of instant {} at {:.0} kHz (Hammer projection) with the −3 dB mainlobe and the sidelobe region (−15 dB floor) outlined and the maximum marked (thesis Fig. 6.1).", records[mid].frame, freq / 1e3) });
    }
    // −6 dB contours per instant (Fig. 6.8).
    let panels = records
        .iter()
        .zip(gains)
        .map(|(r, g)| ContourPanel {
            label: format!("instant {}", r.frame),
            maps: freqs
                .iter()
                .enumerate()
                .map(|(fi, &fr)| FrequencyMap {
                    frequency_hz: fr,
                    gain_db: gain_db(&g[fi * n..(fi + 1) * n]),
                })
                .collect(),
        })
        .collect();
    let f = crate::figures::map::contour_panels(
        &ContourPanelsData {
            grid,
            level_db: Some(-6.0),
            panels,
            title: Some("−6 dB contours, lowest (blue) to highest frequency (red)".into()),
        },
        &dir.join("contours"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "−6 dB contours of all frequencies, blue (low) to red (high), one panel per instant (thesis Fig. 6.8).".into() });
    // Sensitivities over the cycle (Fig. 6.6).
    let f = crate::figures::charts::sensitivity_cycle(
        &SensitivityData {
            instants: rows.iter().map(|r| r.instant as f64).collect(),
            series: vec![SensitivitySeries {
                label: "mean over frequency".into(),
                mainlobe: rows.iter().map(|r| Some(r.mainlobe_sensitivity)).collect(),
                sidelobe: rows.iter().map(|r| Some(r.sidelobe_sensitivity)).collect(),
            }],
            unit: Some("sr (linear gain × solid angle)".into()),
            title: Some("Total sensitivity over the cycle".into()),
        },
        &dir.join("sensitivity"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "Total sensitivity of the mainlobe and the sidelobes over the cycle, mean over frequency (thesis Fig. 6.6).".into() });
    // Overlap histograms with the KS result (Fig. 6.7).
    // Only the shapes that entered the KS test, and the caption says which.
    if let Some(k) = ks.result {
        let n = ks.samples.shapes.len();
        let f = crate::figures::charts::overlap_histograms(
            &OverlapData {
                mainlobe: ks.samples.mainlobe.clone(),
                sidelobe: ks.samples.sidelobe.clone(),
                ks: Ks {
                    statistic: k.statistic,
                    pvalue: k.pvalue,
                },
                bins: None,
                title: Some(format!(
                    "Mean beam overlap of {n} {}: mainlobe vs dominant sidelobe",
                    ks.samples.selection.describe()
                )),
            },
            &dir.join("overlaps"),
        )?;
        figs.push(FigureRef { path: f.png, caption: format!("Histograms of the mean adjacent-frequency overlap of the mainlobe and of the dominant sidelobe, with the two-sample KS test (thesis Fig. 6.7). {}", ks.describe()) });
    }
    // Fitted shapes over the cycle (Fig. 4.4): the boundary of the hex mesh.
    let quads = deform::surface::boundary_triangles(&model.mesh, |_| true);
    let f = crate::figures::raster::shapes_cycle(
        &ShapesData {
            triangles: quads.surface.triangles.clone(),
            instants: shapes
                .iter()
                .map(|(frame, nodes)| ShapeInstant {
                    label: format!("instant {frame}"),
                    vertices: quads.nodes.iter().map(|&v| nodes[v]).collect(),
                })
                .collect(),
            view: None,
            columns: None,
            title: Some("Fitted shapes over the cycle".into()),
        },
        &dir.join("shapes"),
    )?;
    figs.push(FigureRef {
        path: f.png,
        caption: "The fitted ear shape at every instant of the cycle (thesis Fig. 4.4).".into(),
    });
    Ok(figs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lobes::sample::{KsSelection, ShapeOverlaps};

    fn shapes() -> Vec<ShapeOverlaps> {
        let s = |mainlobe, sidelobe, strong_sidelobes| ShapeOverlaps {
            mainlobe,
            sidelobe,
            strong_sidelobes,
        };
        vec![
            s(0.9, Some(0.2), true),
            s(0.7, None, false),
            s(0.8, Some(0.3), true),
            s(0.6, Some(0.5), false),
            s(0.85, None, true),
        ]
    }

    #[test]
    fn ks_report_names_the_tested_shapes_and_counts() {
        let names: Vec<ShapeName> = (0..5).map(|i| ShapeName::Instant(10 + i)).collect();
        let r = ks_report(&shapes(), &names, &LobeSettings::default()).unwrap();
        let j = r.summary();
        assert_eq!(j.shapes, [ShapeName::Instant(10), ShapeName::Instant(12)]);
        assert_eq!(j.undefined_sidelobe, [ShapeName::Instant(14)]);
        assert_eq!((j.mainlobe_n, j.sidelobe_n, j.shapes_in_sample), (2, 2, 2));
        assert_eq!(j.candidates, 5);
        assert_eq!(j.sample, KsSelection::StrongSidelobes);
        // both mainlobe overlaps above both sidelobe ones: D = 1, exact p = 2 / C(4, 2)
        assert_eq!(j.statistic, Some(1.0));
        assert!((j.pvalue.unwrap() - 1.0 / 3.0).abs() < 1e-12, "{j:?}");
        assert_eq!(j.method, Some(lobes::ks::KsMethod::Exact));
        assert!(j.reason.is_none());
        let d = r.describe();
        assert!(
            d.contains("on the 2 shapes with strong sidelobes (mean T_SL ≥ 3 × mean T_ML, D = amplitude) of 5 shapes (instants 10, 12)")
                && d.contains("1 more left out"),
            "{d}"
        );
        // every shape with a sidelobe, named as a batch names them
        let names: Vec<ShapeName> = (0..5)
            .map(|i| ShapeName::Path(format!("bat1/c1/{i}")))
            .collect();
        let settings = LobeSettings {
            ks_sample: KsSelection::WithSidelobe,
            ..LobeSettings::default()
        };
        let r = ks_report(&shapes(), &names, &settings).unwrap();
        assert_eq!(
            serde_json::to_value(r.summary().shapes).unwrap(),
            serde_json::json!(["bat1/c1/0", "bat1/c1/2", "bat1/c1/3"])
        );
        assert!(r.describe().contains("(bat1/c1/0, bat1/c1/2, bat1/c1/3)"));
        // one strong shape: no test, null statistic and the reason
        let one = &shapes()[..2];
        let r = ks_report(one, &names[..2], &LobeSettings::default()).unwrap();
        let j = serde_json::to_value(r.summary()).unwrap();
        assert!(j["statistic"].is_null() && j["pvalue"].is_null() && j["method"].is_null());
        assert_eq!(
            j["reason"],
            "1 of 2 shapes has strong sidelobes and a defined sidelobe overlap; the KS test needs at least 2"
        );
        assert!(r.describe().starts_with("No KS test: 1 of 2 shapes"));
    }
}
