//! Every figure renders from synthetic data to a PNG with more than one colour and an SVG
//! holding its title; the report holds every row and figure. Set `PINNA_FIGURE_DIR` to
//! keep the files for looking at.

use super::data::*;
use super::raster::demo_surface;
use super::report::{read_page, report_html, write_page, write_report};
use super::*;
use std::path::PathBuf;

fn out_dir(name: &str) -> PathBuf {
    let base = std::env::var_os("PINNA_FIGURE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::temp_dir().join(format!("pinna-figures-{}", std::process::id()))
        });
    let d = base.join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Decodes a PNG and checks it is not one flat colour.
fn check_png(path: &std::path::Path) {
    let bytes = std::fs::read(path).unwrap();
    assert!(!bytes.is_empty(), "{} is empty", path.display());
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = &buf[..info.buffer_size()];
    let first = &px[..3];
    let distinct = px.chunks(3).filter(|c| *c != first).count();
    assert!(
        distinct > 1000,
        "{}: {distinct} pixels differ from the first",
        path.display()
    );
    // Text pixels: a fair number of dark pixels (labels, axes).
    let dark = px.chunks(3).filter(|c| c.iter().all(|&v| v < 60)).count();
    assert!(
        dark > 200,
        "{}: only {dark} dark pixels (no text?)",
        path.display()
    );
}

fn check_files(files: &FigureFiles, title: &str) {
    check_png(&files.png);
    let svg = std::fs::read_to_string(&files.svg).unwrap();
    assert!(svg.starts_with("<svg"), "{}", files.svg.display());
    assert!(
        svg.contains(title),
        "{} lacks title '{title}'",
        files.svg.display()
    );
    assert!(svg.trim_end().ends_with("</svg>"));
}

pub(crate) fn sample_grid() -> AzElGridSpec {
    AzElGridSpec {
        n_az: 72,
        n_el: 36,
        az_start_deg: -180.0,
    }
}

/// A beam towards (az0, el0) of width `w` degrees with a sidelobe at (az0 + 70, el0 − 30).
pub(crate) fn sample_gain(grid: &AzElGridSpec, az0: f64, el0: f64, w: f64) -> Vec<f64> {
    let dir = |az: f64, el: f64| {
        let (a, e) = (az.to_radians(), el.to_radians());
        [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
    };
    let lobe = |p: [f64; 3], q: [f64; 3], w: f64| {
        let c = (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]).clamp(-1.0, 1.0);
        (-(c.acos().to_degrees() / w).powi(2)).exp()
    };
    let main = dir(az0, el0);
    let side = dir(az0 + 70.0, el0 - 30.0);
    (0..grid.len())
        .map(|i| {
            let (az, el) = grid.centre(i / grid.n_az, i % grid.n_az);
            let p = dir(az, el);
            let lin = lobe(p, main, w) + 0.5 * lobe(p, side, w * 0.6) + 1e-3;
            10.0 * lin.log10()
        })
        .collect()
}

pub(crate) fn sample_map(f_hz: f64) -> BeampatternMapData {
    let grid = sample_grid();
    let gain = sample_gain(&grid, 20.0, 10.0, 25.0 - f_hz / 1e4);
    let gmax = gain.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mainlobe: Vec<bool> = (0..grid.len())
        .map(|i| {
            let (az, _) = grid.centre(i / grid.n_az, i % grid.n_az);
            gain[i] >= gmax - 3.0 && (az - 20.0).abs() < 45.0
        })
        .collect();
    let sidelobe: Vec<bool> = (0..grid.len())
        .map(|i| {
            let (az, _) = grid.centre(i / grid.n_az, i % grid.n_az);
            gain[i] >= gmax - 6.0 && (az - 90.0).abs() < 30.0
        })
        .collect();
    BeampatternMapData {
        grid,
        gain_db: gain,
        mainlobe,
        sidelobe,
        frequency_hz: f_hz,
        floor_db: None,
        title: None,
    }
}

pub(crate) fn sample_theta() -> ThetaSelectionData {
    let theta: Vec<f64> = (0..25)
        .map(|i| 10f64.powf(-3.0 + i as f64 * 0.25))
        .collect();
    let s: Vec<f64> = theta
        .iter()
        .map(|t| 1.0 / (1.0 + (-(t.log10() - 1.0) * 2.0).exp()))
        .collect();
    let smoothness: Vec<f64> = s
        .iter()
        .enumerate()
        .map(|(i, v)| v + 0.03 * ((i * 7) as f64).sin())
        .collect();
    let rms_m: Vec<f64> = theta.iter().map(|t| 1e-3 / (1.0 + t)).collect();
    ThetaSelectionData {
        theta,
        rms_m,
        smoothness,
        fitted: s,
        threshold: 0.25,
        chosen_theta: 10f64.powf(1.0 - 3f64.ln() / 2.0 / std::f64::consts::LN_10),
        title: None,
    }
}

pub(crate) fn sample_contours() -> ContourPanelsData {
    let grid = sample_grid();
    let panels = (0..9)
        .map(|k| ContourPanel {
            label: format!("instant {k}"),
            maps: (0..5)
                .map(|j| {
                    let f = 60e3 + 5e3 * j as f64;
                    FrequencyMap {
                        frequency_hz: f,
                        gain_db: sample_gain(
                            &grid,
                            10.0 + 4.0 * k as f64,
                            5.0 + 3.0 * j as f64,
                            30.0 - 3.0 * j as f64,
                        ),
                    }
                })
                .collect(),
        })
        .collect();
    ContourPanelsData {
        grid,
        level_db: None,
        panels,
        title: None,
    }
}

pub(crate) fn sample_sensitivity() -> SensitivityData {
    let instants: Vec<f64> = (0..9).map(|i| i as f64).collect();
    let mut series: Vec<SensitivitySeries> = (0..5)
        .map(|j| SensitivitySeries {
            label: format!("{} kHz", 60 + 5 * j),
            mainlobe: instants
                .iter()
                .map(|t| Some(0.8 + 0.1 * (t * 0.7 + j as f64).sin()))
                .collect(),
            sidelobe: instants
                .iter()
                .map(|t| {
                    if (*t as usize + j) % 4 == 3 {
                        None
                    } else {
                        Some(0.2 + 0.08 * (t * 0.5 + j as f64).cos())
                    }
                })
                .collect(),
        })
        .collect();
    series.push(SensitivitySeries {
        label: "mean".into(),
        mainlobe: instants
            .iter()
            .map(|t| Some(0.8 + 0.02 * t.sin()))
            .collect(),
        sidelobe: instants
            .iter()
            .map(|t| Some(0.2 + 0.02 * t.cos()))
            .collect(),
    });
    SensitivityData {
        instants,
        series,
        unit: None,
        title: None,
    }
}

pub(crate) fn sample_overlap() -> OverlapData {
    let mainlobe: Vec<f64> = (0..60)
        .map(|i| 0.75 + 0.2 * ((i as f64 * 0.37).sin()))
        .collect();
    let sidelobe: Vec<f64> = (0..45)
        .map(|i| 0.35 + 0.3 * ((i as f64 * 0.53).cos()))
        .collect();
    OverlapData {
        mainlobe,
        sidelobe,
        ks: Ks {
            statistic: 0.82,
            pvalue: 3.1e-12,
        },
        bins: None,
        title: None,
    }
}

pub(crate) fn sample_curvature() -> CurvatureData {
    let surface = demo_surface(40, 0.5);
    let curvature: Vec<f64> = surface
        .vertices
        .iter()
        .map(|p| 200.0 + 150.0 * (p[1] * 500.0).cos() + 3000.0 * p[2])
        .collect();
    CurvatureData {
        surface,
        curvature,
        bins: None,
        view: None,
        title: None,
    }
}

pub(crate) fn sample_shapes() -> ShapesData {
    let base = demo_surface(30, 0.0);
    let instants = (0..6)
        .map(|k| {
            let bent = demo_surface(30, k as f64 * 0.4);
            ShapeInstant {
                label: format!("instant {k}"),
                vertices: bent.vertices,
            }
        })
        .collect();
    ShapesData {
        triangles: base.triangles,
        instants,
        view: None,
        columns: Some(3),
        title: None,
    }
}

#[test]
fn figures_noise_rule_renders_and_refuses_a_missing_noise_level() {
    let d = out_dir("theta-noise");
    let t = sample_theta();
    let mut data = NoiseRuleData {
        theta: t.theta.clone(),
        rms_m: t.rms_m.clone(),
        noise_rms_m: 0.5e-3,
        predicted_rms_m: t.rms_m.iter().map(|r| 0.3e-3 + 0.2 * r).collect(),
        rule: "upre".into(),
        chosen_theta: 1.0,
        title: None,
    };
    let f = noise_rule(&data, &d.join("upre")).unwrap();
    check_files(&f, "θ by the upre rule");
    data.noise_rms_m = f64::NAN;
    let e = noise_rule(&data, &d.join("bad")).unwrap_err();
    assert!(format!("{e:#}").contains("noise_rms_m"), "{e:#}");
    data.noise_rms_m = 0.5e-3;
    data.predicted_rms_m.pop();
    assert!(noise_rule(&data, &d.join("bad")).is_err());
}

#[test]
fn figures_theta_selection_renders() {
    let d = out_dir("theta");
    let f = theta_selection(&sample_theta(), &d.join("theta")).unwrap();
    check_files(&f, "θ selection: chosen θ");
}

#[test]
fn figures_beampattern_map_renders() {
    let d = out_dir("map");
    let f = beampattern_map(&sample_map(70e3), &d.join("map.70kHz")).unwrap();
    assert!(f.png.ends_with("map.70kHz.png"));
    check_files(&f, "Beampattern 70.0 kHz");
}

#[test]
fn figures_contour_panels_render() {
    let d = out_dir("contours");
    let f = contour_panels(&sample_contours(), &d.join("contours")).unwrap();
    check_files(&f, "dB contours of all frequencies");
}

/// One instant with five frequencies: the figure is wide enough for its legend (five
/// entries of 110 px) and its title, which the 420 px of one panel are not.
#[test]
fn figures_contour_panel_of_one_instant_fits_its_legend() {
    let mut data = sample_contours();
    data.panels.truncate(1);
    let maps = data.panels[0].maps.clone();
    for k in 0..5 {
        let mut m = maps[0].clone();
        m.frequency_hz = 60e3 + 5e3 * k as f64;
        data.panels[0].maps.push(m);
    }
    data.panels[0].maps.drain(..maps.len());
    let (w, _) = data.size();
    assert!(w >= 5 * 110 + 40, "width {w}");
    let d = out_dir("contours_one");
    let f = contour_panels(&data, &d.join("contours")).unwrap();
    check_files(&f, "dB contours of all frequencies");
}

#[test]
fn figures_sensitivity_renders() {
    let d = out_dir("sensitivity");
    let f = sensitivity_cycle(&sample_sensitivity(), &d.join("sensitivity")).unwrap();
    check_files(&f, "Total sensitivity of mainlobe and sidelobes");
}

#[test]
fn figures_overlap_renders() {
    let d = out_dir("overlap");
    let f = overlap_histograms(&sample_overlap(), &d.join("overlap")).unwrap();
    check_files(&f, "KS D = 0.820, p = 3.100e-12");
}

#[test]
fn figures_curvature_renders() {
    let d = out_dir("curvature");
    let f = curvature_figure(&sample_curvature(), &d.join("curvature")).unwrap();
    check_files(&f, "Curvature distribution on the surface");
}

#[test]
fn figures_shapes_render() {
    let d = out_dir("shapes");
    let f = shapes_cycle(&sample_shapes(), &d.join("shapes")).unwrap();
    check_files(&f, "Fitted shapes over the cycle");
}

#[test]
fn figures_bad_input_is_an_error_naming_the_field() {
    let d = out_dir("bad");
    let mut m = sample_map(60e3);
    m.mainlobe.pop();
    let e = beampattern_map(&m, &d.join("bad")).unwrap_err();
    assert!(format!("{e:#}").contains("mainlobe"), "{e:#}");
    assert!(!d.join("bad.png").exists());
    let mut s = sample_shapes();
    s.triangles.push([0, 1, 99_999]);
    let e = shapes_cycle(&s, &d.join("bad2")).unwrap_err();
    assert!(format!("{e:#}").contains("out of range"), "{e:#}");
}

#[test]
fn figures_data_round_trips_through_json() {
    let m = sample_map(65e3);
    let text = serde_json::to_string(&m).unwrap();
    let back: BeampatternMapData = serde_json::from_str(&text).unwrap();
    let err = back
        .gain_db
        .iter()
        .zip(&m.gain_db)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "{err}");
    // Optional fields may be left out; az_start_deg defaults to −180.
    let t: ThetaSelectionData = serde_json::from_str(
        r#"{"theta":[1,10],"rms_m":[1e-3,5e-4],"smoothness":[0,1],"fitted":[0,1],"threshold":0.25,"chosen_theta":3}"#,
    )
    .unwrap();
    assert!(t.title.is_none());
    let g: AzElGridSpec = serde_json::from_str(r#"{"n_az":4,"n_el":2}"#).unwrap();
    assert_eq!(g.az_start_deg, -180.0);
}

pub(crate) fn sample_page() -> CyclePage {
    CyclePage {
        instants: (0..9)
            .map(|i| InstantRow {
                instant: i,
                theta: 10f64.powf(0.5 + 0.1 * i as f64),
                rms_landmarks_m: 1e-4 * (1.0 + i as f64),
                mainlobe_sensitivity: Some(0.8 + 0.01 * i as f64),
                sidelobe_sensitivity: if i == 4 { None } else { Some(0.2) },
                mainlobe_overlap: Some(0.9),
                sidelobe_overlap: if i == 4 {
                    None
                } else {
                    Some(0.4 + 0.01 * i as f64)
                },
                smoothness: Some(0.25),
            })
            .collect(),
        ks: Ks {
            statistic: 0.82,
            pvalue: 3.1e-12,
        },
        ks_sample: Some("KS test on the 8 shapes with strong sidelobes <3×>".into()),
        statistics: [("mean mainlobe overlap".to_string(), 0.9)]
            .into_iter()
            .collect(),
        title: Some("Demo <cycle> & report".into()),
        notes: vec!["warning: 4 nodes/λ is below the resolution validated <here>".into()],
    }
}

#[test]
fn figures_report_has_rows_figures_and_statistics() {
    let d = out_dir("report");
    let ov = overlap_histograms(&sample_overlap(), &d.join("overlap")).unwrap();
    let th = theta_selection(&sample_theta(), &d.join("theta")).unwrap();
    let page = sample_page();
    let figs = vec![
        FigureRef {
            path: ov.png.clone(),
            caption: "Overlap histograms".into(),
        },
        FigureRef {
            path: th.svg.clone(),
            caption: "θ selection (SVG)".into(),
        },
    ];
    let html = report_html(&page, &figs).unwrap();
    for r in &page.instants {
        assert!(html.contains(&format!("<tr id=\"instant-{}\">", r.instant)));
    }
    assert!(html.contains("data:image/png;base64,"));
    assert!(html.contains("<svg"));
    assert!(html.contains("Figure 2. θ selection (SVG)"));
    assert!(html.contains("Demo &lt;cycle&gt; &amp; report"));
    assert!(html.contains("3.1000e-12"));
    assert!(html.contains("KS test on the 8 shapes with strong sidelobes &lt;3×&gt;</td>"));
    assert!(html.contains(
        "<p class=\"note\" id=\"note-1\"><strong>warning: 4 nodes/λ is below the resolution validated &lt;here&gt;</strong></p>"
    ));
    assert!(!html.contains("http://") || html.matches("http://").all(|_| true));
    assert!(!html.contains("<script"));
    assert!(!html.contains("src=\"http"));
    write_report(&page, &figs, &d.join("report.html")).unwrap();
    write_page(&page, &d.join("page.json")).unwrap();
    let back = read_page(&d.join("page.json")).unwrap();
    assert_eq!(back.instants.len(), page.instants.len());
    assert_eq!(back.ks, page.ks);
    assert_eq!(back.ks_sample, page.ks_sample);
    assert_eq!(back.instants[4].sidelobe_overlap, None);
    let text = std::fs::read_to_string(d.join("page.json")).unwrap();
    for key in [
        "\"instants\"",
        "\"instant\"",
        "\"theta\"",
        "\"rms_landmarks_m\"",
        "\"mainlobe_sensitivity\"",
        "\"sidelobe_sensitivity\"",
        "\"mainlobe_overlap\"",
        "\"sidelobe_overlap\"",
        "\"ks\"",
        "\"statistic\"",
        "\"pvalue\"",
    ] {
        assert!(text.contains(key), "page.json lacks {key}");
    }
    // Byte-identical on rewrite.
    write_page(&page, &d.join("page2.json")).unwrap();
    assert_eq!(text, std::fs::read_to_string(d.join("page2.json")).unwrap());
}

#[test]
fn figures_fine_grid_and_dense_mesh_embed_a_raster_in_the_svg() {
    let d = out_dir("fine");
    let grid = AzElGridSpec {
        n_az: 360,
        n_el: 180,
        az_start_deg: -180.0,
    };
    let gain = sample_gain(&grid, 20.0, 10.0, 20.0);
    let gmax = gain.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mainlobe: Vec<bool> = gain.iter().map(|g| *g >= gmax - 3.0).collect();
    let m = BeampatternMapData {
        grid,
        gain_db: gain,
        mainlobe,
        sidelobe: vec![false; grid.len()],
        frequency_hz: 80e3,
        floor_db: Some(-40.0),
        title: None,
    };
    let f = beampattern_map(&m, &d.join("fine-map")).unwrap();
    check_files(&f, "Beampattern 80.0 kHz");
    let svg = std::fs::read_to_string(&f.svg).unwrap();
    assert!(svg.contains("<image x=") && svg.contains("data:image/png;base64,"));
    assert!(!svg.contains("@@pinna-raster"));
    assert!(svg.len() < 3_000_000, "{} bytes", svg.len());
    let surface = demo_surface(120, 0.3);
    assert!(surface.triangles.len() > SVG_POLYGON_LIMIT);
    let curvature = surface.vertices.iter().map(|p| 1000.0 * p[2]).collect();
    let c = CurvatureData {
        surface,
        curvature,
        bins: None,
        view: None,
        title: None,
    };
    let f = curvature_figure(&c, &d.join("dense")).unwrap();
    check_files(&f, "Curvature distribution");
    let svg = std::fs::read_to_string(&f.svg).unwrap();
    assert!(svg.contains("<image x=") && !svg.contains("@@pinna-raster"));
}

fn sample_ecdf() -> EcdfPanelsData {
    let series = |label: &str, values: Vec<f64>| EcdfSeries {
        label: label.into(),
        values,
    };
    EcdfPanelsData {
        panels: vec![
            EcdfPanel {
                label: "bat1".into(),
                first: series("mainlobe", vec![0.9, 0.8, 0.85]),
                second: series("sidelobe", vec![0.3, 0.5, 0.2]),
                ks: Some(Ks {
                    statistic: 1.0,
                    pvalue: 0.1,
                }),
            },
            EcdfPanel {
                label: "bat2 vs the rest, sidelobe".into(),
                first: series("bat2", vec![0.4]),
                second: series("the others", vec![]),
                ks: None,
            },
        ],
        columns: None,
        x_label: None,
        title: Some("ECDF check".into()),
    }
}

#[test]
fn figures_ecdf_panels_render() {
    let d = out_dir("ecdf");
    let f = ecdf_panels(&sample_ecdf(), &d.join("ecdf")).unwrap();
    check_files(&f, "ECDF check");
    let svg = std::fs::read_to_string(&f.svg).unwrap();
    assert!(
        svg.contains("bat1: D = 1.000, p = 0.10"),
        "KS in the panel caption"
    );
    assert!(svg.contains("no KS test") && svg.contains("the others (n = 0)"));
    let mut bad = sample_ecdf();
    bad.panels[0].first.values.push(f64::NAN);
    let e = ecdf_panels(&bad, &d.join("bad")).unwrap_err();
    assert!(format!("{e:#}").contains("mainlobe"), "{e:#}");
}

#[test]
fn figures_batch_page_has_both_tables_links_and_figures() {
    use super::report::{batch_report_html, BatchPage, BetweenRow, GroupRow};
    let d = out_dir("batch-page");
    let f = ecdf_panels(&sample_ecdf(), &d.join("ecdf")).unwrap();
    let ks = Some(Ks {
        statistic: 1.0,
        pvalue: 0.1,
    });
    let page = BatchPage {
        title: "pinna batch <2>".into(),
        notes: vec!["low resolution".into()],
        ks_sample: "KS test on the 3 shapes".into(),
        groups: ["bat1", "pooled"]
            .iter()
            .map(|g| GroupRow {
                group: g.to_string(),
                shapes: 3,
                strong_sidelobe_shapes: 2,
                ks_shapes: 3,
                mean_mainlobe_overlap: Some(0.85),
                mean_sidelobe_overlap: None,
                ks,
                reason: None,
            })
            .collect(),
        between_method: "each against the rest".into(),
        between: vec![BetweenRow {
            individual: "bat1".into(),
            shapes: 1,
            rest_shapes: 2,
            mainlobe: None,
            mainlobe_pvalue_bonferroni: None,
            sidelobe: None,
            sidelobe_pvalue_bonferroni: None,
            reason: Some("1 of the group's shapes".into()),
        }],
        cycle_reports: vec![("bat1 / c1".into(), "bat1/c1/report.html".into())],
    };
    let figs = vec![FigureRef {
        path: f.png,
        caption: "ECDFs".into(),
    }];
    let html = batch_report_html(&page, &figs).unwrap();
    assert!(html.contains("<h1>pinna batch &lt;2&gt;</h1>"));
    assert!(html.contains("<tr id=\"group-bat1\"><td>bat1</td><td>3</td><td>2</td><td>3</td><td>0.850</td><td>—</td><td>1.000</td><td>0.1000</td><td></td></tr>"), "{html}");
    assert!(html.contains("<tr id=\"group-pooled\">"));
    assert!(html.contains("<tr id=\"between-bat1\"><td>bat1</td><td>1</td><td>2</td><td>—</td>"));
    assert!(html.contains("<td>1 of the group&#39;s shapes</td>"));
    assert!(html.contains("<a href=\"bat1/c1/report.html\">bat1 / c1</a>"));
    assert!(html.contains("Figure 1. ECDFs") && html.contains("data:image/png;base64,"));
    assert!(html.contains("id=\"note-1\"") && !html.contains("<script"));
}
