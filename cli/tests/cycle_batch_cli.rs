//! `pinna cycle` config errors (named key and fix, before any computation) and
//! `pinna batch`: two shards run separately (1 thread) + collect equal one unsharded run
//! (3 threads), a rerun repeats no finished task, and the Slurm script is valid bash
//! (cli/tests/slurm_cli.rs runs it on a real scheduler).

mod common;
use common::pinna;

use std::path::{Path, PathBuf};

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
/// Every shape of a batch summary as (`individual/cycle/instant`, its summary row).
fn shape_rows(summary: &serde_json::Value) -> Vec<(String, serde_json::Value)> {
    let mut out = Vec::new();
    for c in summary["cycles"].as_array().unwrap() {
        for r in c["summary"]["instants"].as_array().unwrap() {
            let name = format!(
                "{}/{}/{}",
                c["individual"].as_str().unwrap(),
                c["name"].as_str().unwrap(),
                r["instant"]
            );
            out.push((name, r.clone()));
        }
    }
    out
}

fn temp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-{name}-"))
        .tempdir()
        .unwrap()
}

/// A coarse phantom (0.4 mm, `instants` frames) in `dir`.
fn phantom(dir: &Path, seed: u64, instants: usize) {
    let o = pinna()
        .args(["phantom", "--voxel-mm", "0.4", "--json", "--seed"])
        .arg(seed.to_string())
        .args(["--instants", &instants.to_string(), "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

const INPUT: &str = r#"
ct = "ph/ct.h5"
calibration = "ph/calibration.json"
observations = "ph/observations.csv"
correspondence = "ph/correspondence.csv"
ear_canal_mm = [0.0, 0.0, 2.0]
"#;

fn cycle_config(dir: &Path, input: &str, rest: &str) -> PathBuf {
    let p = dir.join("cycle.toml");
    std::fs::write(
        &p,
        format!("[input]\n{input}\n{rest}\n[output]\ndir = \"out\"\n"),
    )
    .unwrap();
    p
}

#[test]
fn bad_configs_name_the_key_and_the_fix_before_computing() {
    let dir_tmp = temp("cycle-config");
    let dir = dir_tmp.path();
    phantom(&dir.join("ph"), 1, 2);
    let cases: Vec<(String, String, &[&str])> = vec![
        (
            INPUT.replace("ph/ct.h5", "ph/missing.h5"),
            String::new(),
            &["input.ct", "missing.h5", "no such file"],
        ),
        (
            INPUT.to_string(),
            "[acoustics]\nfrequency_khz = [60, 80]\n".into(),
            &["frequency_khz", "unknown field"],
        ),
        (
            INPUT.to_string(),
            "[acoustics]\nfrequencies_khz = [60000, 80000]\n".into(),
            &["acoustics.frequencies_khz", "looks like Hz", "write 60"],
        ),
        (
            INPUT.to_string(),
            "[acoustics]\nfrequencies_khz = [60, 80]\ngrid_mm = 2.0\n".into(),
            &["acoustics.frequencies_khz", "not resolved", "grid_mm ≤"],
        ),
        (
            INPUT.to_string(),
            "[acoustics]\nmargin_mm = 0.002\n".into(),
            &["acoustics.margin_mm", "looks like metres"],
        ),
        (
            INPUT.to_string(),
            "[fit]\nthreshold = 25\n".into(),
            &["fit.threshold", "fraction"],
        ),
        (
            INPUT.to_string(),
            "[lobes]\ndirectivity = \"intensity\"\n".into(),
            &[
                "lobes.directivity = \"intensity\"",
                "\"amplitude\"",
                "\"power\"",
            ],
        ),
        (
            INPUT.to_string(),
            "[lobes]\nks_sample = \"all\"\n".into(),
            &[
                "lobes.ks_sample = \"all\"",
                "\"strong_sidelobes\"",
                "\"with_sidelobe\"",
            ],
        ),
        (
            INPUT.to_string(),
            "[lobes]\nstrong_ratio = -3.0\n".into(),
            &["lobes.strong_ratio = -3", "positive"],
        ),
        (
            INPUT.to_string(),
            "[lobes]\nratio = 3.0\n".into(),
            &["ratio", "unknown field"],
        ),
        (
            INPUT.replace("[0.0, 0.0, 2.0]", "[0.0, 0.0, 200.0]"),
            String::new(),
            &["input.ear_canal_mm", "outside the CT volume", "millimetres"],
        ),
    ];
    for (input, rest, expect) in cases {
        let cfg = cycle_config(dir, &input, &rest);
        let o = pinna()
            .args(["cycle", "--quiet", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{rest}: {err}");
        for e in expect {
            assert!(err.contains(e), "expected `{e}` in: {err}");
        }
        assert!(
            !dir.join("out").join("tasks").exists(),
            "{rest}: work started before the config was checked"
        );
    }
    // A valid config: --dry-run plans 2 shapes × (1 fit + 2 frequencies) and estimates.
    let cfg = cycle_config(
        dir,
        INPUT,
        "[fit]\nantitragus_top_mm = 5.0\n[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n",
    );
    let o = pinna()
        .args(["cycle", "--dry-run", "--json", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["plan"]["tasks"].as_array().unwrap().len(), 6);
    let e = &v["estimate"][0];
    assert_eq!(e["fits_pending"], 2);
    assert!(e["solve_memory_bytes"].as_u64().unwrap() > 0 && e["seconds"].as_f64().unwrap() > 0.0);
    let _ = std::fs::remove_dir_all(dir);
}

fn batch_config(dir: &Path, out: &str) -> PathBuf {
    let mut text = format!(
        "[fit]\nantitragus_top_mm = 5.0\ntheta_count = 24\n[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n[output]\ndir = \"{out}\"\n"
    );
    for bat in ["bat1", "bat2"] {
        text.push_str(&format!(
            "[[cycle]]\nindividual = \"{bat}\"\nname = \"c1\"\n[cycle.input]\nct = \"{bat}/ct.h5\"\ncalibration = \"{bat}/calibration.json\"\nobservations = \"{bat}/observations.csv\"\ncorrespondence = \"{bat}/correspondence.csv\"\near_canal_mm = [0.0, 0.0, 2.0]\n"
        ));
    }
    let p = dir.join(format!("{out}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The `ks` of a summary group against the rows it was computed from: the shapes
/// `selection` takes (strong sidelobes, or any sidelobe, and a defined sidelobe overlap),
/// both samples from them, and the statistic of `lobes::ks_2samp` on exactly those
/// values, or no test with the reason below 2 shapes.
fn check_ks(ks: &serde_json::Value, rows: &[(String, serde_json::Value)], selection: &str) {
    let taken: Vec<&(String, serde_json::Value)> = rows
        .iter()
        .filter(|(_, r)| {
            r["sidelobe_overlap"].is_number()
                && (selection == "with_sidelobe" || r["strong_sidelobes"] == true)
        })
        .collect();
    let n = taken.len();
    assert_eq!(ks["sample"], selection, "{ks}");
    assert_eq!(ks["candidates"], rows.len(), "{ks}");
    assert_eq!(ks["shapes_in_sample"], n, "{ks}");
    assert_eq!(
        (ks["mainlobe_n"].as_u64(), ks["sidelobe_n"].as_u64()),
        (Some(n as u64), Some(n as u64))
    );
    let names: Vec<serde_json::Value> = taken
        .iter()
        .map(|(name, r)| {
            if name.is_empty() {
                r["instant"].clone()
            } else {
                name.clone().into()
            }
        })
        .collect();
    assert_eq!(ks["shapes"], serde_json::Value::from(names), "{ks}");
    if n >= 2 {
        let v = |key: &str| -> Vec<f64> {
            taken
                .iter()
                .map(|(_, r)| r[key].as_f64().unwrap())
                .collect()
        };
        let want = lobes::ks_2samp(
            &v("mainlobe_overlap"),
            &v("sidelobe_overlap"),
            lobes::KsMethod::Auto,
        )
        .unwrap();
        assert_eq!(ks["statistic"].as_f64(), Some(want.statistic), "{ks}");
        assert_eq!(ks["pvalue"].as_f64(), Some(want.pvalue), "{ks}");
        assert!(ks["reason"].is_null());
    } else {
        assert!(ks["statistic"].is_null() && ks["pvalue"].is_null(), "{ks}");
        let reason = ks["reason"].as_str().unwrap();
        assert!(
            reason.starts_with(&format!("{n} of {} shapes", rows.len()))
                && reason.contains("the KS test needs at least 2"),
            "{reason}"
        );
    }
}

fn batch(args: &[&str], config: &Path) -> serde_json::Value {
    batch_on(args, config, None)
}

/// `pinna batch ARGS` with `RAYON_NUM_THREADS` set when `threads` is given.
fn batch_on(args: &[&str], config: &Path, threads: Option<usize>) -> serde_json::Value {
    let mut cmd = pinna();
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t.to_string());
    }
    let o = cmd
        .arg("batch")
        .args(args)
        .args(["--quiet", "--json", "--config"])
        .arg(config)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "batch {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn two_shards_and_collect_equal_one_unsharded_run() {
    let dir_tmp = temp("batch");
    let dir = dir_tmp.path();
    // One observed frame per cycle keeps the test to 2 shapes × 2 solves per run.
    for (bat, seed) in [("bat1", 1), ("bat2", 2)] {
        phantom(&dir.join(bat), seed, 2);
        let obs = dir.join(bat).join("observations.csv");
        let text = std::fs::read_to_string(&obs).unwrap();
        let kept: Vec<&str> = text
            .lines()
            .enumerate()
            .filter(|(i, l)| *i == 0 || l.starts_with("0,"))
            .map(|(_, l)| l)
            .collect();
        std::fs::write(&obs, kept.join("\n") + "\n").unwrap();
    }
    let sharded = batch_config(dir, "sharded");
    let whole = batch_config(dir, "whole");

    let plan = batch(&["plan"], &sharded);
    assert_eq!(plan["tasks"], 6, "2 cycles × 1 frame × (1 fit + 2 solves)");
    // Shards on 1 thread, the unsharded run on 3: the results may not depend on the
    // thread count (issue 19: θ differed in the 14th digit, sensitivities in the 7th).
    let s0 = batch_on(&["run", "--shard", "0/2"], &sharded, Some(1));
    let s1 = batch_on(&["run", "--shard", "1/2"], &sharded, Some(1));
    for s in [&s0, &s1] {
        assert_eq!(
            (s["fits_run"].as_u64(), s["solves_run"].as_u64()),
            (Some(1), Some(2))
        );
    }
    // A rerun of a finished shard repeats nothing.
    let again = batch(&["run", "--shard", "1/2"], &sharded);
    assert_eq!(
        (again["fits_run"].as_u64(), again["solves_run"].as_u64()),
        (Some(0), Some(0))
    );
    assert_eq!(again["solves_reused"], 2);
    let a = batch(&["collect"], &sharded);

    let w = batch_on(&["run"], &whole, Some(3));
    assert_eq!(
        (w["fits_run"].as_u64(), w["solves_run"].as_u64()),
        (Some(2), Some(4))
    );
    let b = batch(&["collect"], &whole);
    assert_eq!(a, b, "sharded and unsharded batch summaries differ");
    let bytes = |out: &str| std::fs::read(dir.join(out).join("batch_summary.json")).unwrap();
    assert_eq!(bytes("sharded"), bytes("whole"));
    assert_eq!(a["pooled"]["shapes"], 2);
    for bat in ["bat1", "bat2"] {
        assert_eq!(a["individuals"][bat]["shapes"], 1);
        assert!(dir
            .join(format!("whole/{bat}/c1/beampatterns/frame_00.sofa"))
            .is_file());
    }
    // The KS test takes the thesis's shapes (strong sidelobes) by default; with
    // ks_sample = "with_sidelobe" every shape with a sidelobe. A changed [lobes] reruns
    // no task, only the collection.
    let rows = shape_rows;
    for (lobes, selection) in [
        ("", "strong_sidelobes"),
        (
            "[lobes]\nks_sample = \"with_sidelobe\"\ndirectivity = \"power\"\n",
            "with_sidelobe",
        ),
    ] {
        let cfg = dir.join("lobes.toml");
        std::fs::write(&cfg, std::fs::read_to_string(&sharded).unwrap() + lobes).unwrap();
        let rerun = batch(&["run"], &cfg);
        assert_eq!(
            (rerun["fits_run"].as_u64(), rerun["solves_run"].as_u64()),
            (Some(0), Some(0))
        );
        let s = batch(&["collect"], &cfg);
        assert_eq!(s["lobes"]["ks_sample"], selection);
        assert_eq!(
            s["lobes"]["directivity"],
            if lobes.is_empty() {
                "amplitude"
            } else {
                "power"
            }
        );
        assert_eq!(s["lobes"]["strong_ratio"], 3.0);
        let all = rows(&s);
        check_ks(&s["pooled"]["ks"], &all, selection);
        for bat in ["bat1", "bat2"] {
            let mine: Vec<_> = all
                .iter()
                .filter(|(n, _)| n.starts_with(bat))
                .cloned()
                .collect();
            check_ks(&s["individuals"][bat]["ks"], &mine, selection);
        }
        for c in s["cycles"].as_array().unwrap() {
            let summary = &c["summary"];
            assert_eq!(summary["settings"]["lobes"], s["lobes"]);
            let mine: Vec<_> = summary["instants"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| (String::new(), r.clone()))
                .collect();
            check_ks(&summary["ks"], &mine, selection);
        }
    }

    // The Slurm script: an array over the shards, valid bash.
    let script = dir.join("batch.sbatch");
    let o = pinna()
        .args(["batch", "slurm", "--shards", "3", "--output"])
        .arg(&script)
        .arg("--config")
        .arg(&sharded)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=0-2")
            && text.contains("--shard \"${SLURM_ARRAY_TASK_ID}/3\"")
    );
    let syntax = std::process::Command::new("bash")
        .arg("-n")
        .arg(&script)
        .status()
        .unwrap();
    assert!(syntax.success());
    let _ = std::fs::remove_dir_all(dir);
}

/// A cycle whose θ comes from the predictive-risk rule draws that rule's θ figure
/// (landmark RMS against the stereo noise, estimated prediction RMS) into the report.
#[test]
fn noise_rule_cycle_draws_its_theta_figure() {
    let dir_tmp = temp("cycle-upre");
    let dir = dir_tmp.path();
    phantom(&dir.join("ph"), 3, 2);
    let cfg = cycle_config(
        dir,
        INPUT,
        "[fit]\ntheta = \"upre\"\nantitragus_top_mm = 5.0\ntheta_count = 24\n[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n",
    );
    let o = pinna()
        .args(["cycle", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = dir.join("out/figures/theta_selection.svg");
    let text = std::fs::read_to_string(&svg).expect("a θ figure");
    assert!(text.contains("upre rule"), "{}", svg.display());
    let _ = std::fs::remove_dir_all(dir);
}

/// scipy's `ks_2samp(a, b)` (two-sided, method "auto") of each `[a, b]` pair, as
/// `[statistic, pvalue]`; `None` where python3 with scipy is missing (skipped, or a
/// failure under CI).
fn scipy_ks(pairs: &[(Vec<f64>, Vec<f64>)]) -> Option<Vec<(f64, f64)>> {
    if !common::require_python(&["scipy"], "the scipy KS check of the batch statistics") {
        return None;
    }
    let input = serde_json::to_string(&pairs).unwrap();
    let o = std::process::Command::new("python3")
        .args([
            "-c",
            "import json, sys\nfrom scipy.stats import ks_2samp\n\
             r = [ks_2samp(a, b) for a, b in json.loads(sys.argv[1])]\n\
             print(json.dumps([[float(k.statistic), float(k.pvalue)] for k in r]))",
            &input,
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Vec<(f64, f64)> = serde_json::from_slice(&o.stdout).unwrap();
    Some(v)
}

fn close(got: &serde_json::Value, want: f64, what: &str) {
    let g = got.as_f64().unwrap_or_else(|| panic!("{what}: {got}"));
    assert!(
        (g - want).abs() <= 1e-12 * want.abs().max(1e-300),
        "{what}: {g} vs scipy {want}"
    );
}

/// The batch statistics over individuals (issue 19, item 4): per individual and pooled
/// the KS test of mainlobe vs sidelobe overlaps, each individual against the rest, all
/// checked against scipy on the overlaps of the cycle summaries; and the batch report
/// page with its figures opens in headless Chromium without errors.
#[test]
fn batch_report_compares_individuals_and_opens_in_chromium() {
    let dir_tmp = temp("batch-report");
    let dir = dir_tmp.path();
    // 3 individuals × 1 cycle × 2 observed frames (the rest and the most bent instant of
    // a 3-instant phantom): 6 shapes, 2 per individual.
    let mut text = String::from(
        "[fit]\nantitragus_top_mm = 5.0\ntheta_count = 24\n[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n[lobes]\nks_sample = \"with_sidelobe\"\n[output]\ndir = \"out\"\n",
    );
    for (bat, seed) in [("bat1", 1), ("bat2", 2), ("bat3", 3)] {
        phantom(&dir.join(bat), seed, 3);
        let obs = dir.join(bat).join("observations.csv");
        let csv = std::fs::read_to_string(&obs).unwrap();
        let kept: Vec<&str> = csv
            .lines()
            .enumerate()
            .filter(|(i, l)| *i == 0 || l.starts_with("0,") || l.starts_with("1,"))
            .map(|(_, l)| l)
            .collect();
        std::fs::write(&obs, kept.join("\n") + "\n").unwrap();
        text.push_str(&format!(
            "[[cycle]]\nindividual = \"{bat}\"\nname = \"c1\"\n[cycle.input]\nct = \"{bat}/ct.h5\"\ncalibration = \"{bat}/calibration.json\"\nobservations = \"{bat}/observations.csv\"\ncorrespondence = \"{bat}/correspondence.csv\"\near_canal_mm = [0.0, 0.0, 2.0]\n"
        ));
    }
    let cfg = dir.join("batch.toml");
    std::fs::write(&cfg, text).unwrap();
    let r = batch_on(&["run"], &cfg, Some(2));
    assert_eq!(
        (r["fits_run"].as_u64(), r["solves_run"].as_u64()),
        (Some(6), Some(12))
    );
    let s = batch(&["collect", "--figures"], &cfg);
    let file: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/batch_summary.json")).unwrap())
            .unwrap();
    assert_eq!(file, s, "--json prints batch_summary.json");

    // The overlaps of every shape, from the cycle summaries.
    let rows = shape_rows(&s);
    assert_eq!(rows.len(), 6);
    let bats = ["bat1", "bat2", "bat3"];
    let mine = |bat: &str| -> Vec<(String, serde_json::Value)> {
        rows.iter()
            .filter(|(n, _)| n.starts_with(&format!("{bat}/")))
            .cloned()
            .collect()
    };
    check_ks(&s["pooled"]["ks"], &rows, "with_sidelobe");
    for bat in bats {
        check_ks(&s["individuals"][bat]["ks"], &mine(bat), "with_sidelobe");
    }
    // The KS sample: shapes with a defined sidelobe overlap, as check_ks found them.
    let in_sample = |(_, r): &&(String, serde_json::Value)| r["sidelobe_overlap"].is_number();
    let overlaps = |set: &[&(String, serde_json::Value)], key: &str| -> Vec<f64> {
        set.iter().map(|(_, r)| r[key].as_f64().unwrap()).collect()
    };
    let between = &s["between_individuals"];
    assert_eq!(between["sample"], "with_sidelobe");
    assert_eq!(between["correction"], "bonferroni");
    let mut pairs = Vec::new();
    let mut expect = Vec::new(); // (json path, index into pairs)
    let sample: Vec<&(String, serde_json::Value)> = rows.iter().filter(in_sample).collect();
    let pooled_ml = overlaps(&sample, "mainlobe_overlap");
    if pooled_ml.len() >= 2 {
        pairs.push((pooled_ml, overlaps(&sample, "sidelobe_overlap")));
        expect.push((s["pooled"]["ks"].clone(), "pooled".to_string()));
    }
    let mut tested = 0;
    for bat in bats {
        let b = &between["individuals"][bat];
        let (ours, rest): (Vec<&(String, serde_json::Value)>, Vec<_>) = sample
            .iter()
            .copied()
            .partition(|(n, _)| n.starts_with(&format!("{bat}/")));
        assert_eq!(b["shapes"], ours.len(), "{b}");
        assert_eq!(b["rest_shapes"], rest.len(), "{b}");
        if ours.len() >= 2 && rest.len() >= 2 {
            tested += 1;
            assert!(b["reason"].is_null(), "{b}");
            for lobe in ["mainlobe", "sidelobe"] {
                let key = format!("{lobe}_overlap");
                pairs.push((overlaps(&ours, &key), overlaps(&rest, &key)));
                expect.push((b[lobe].clone(), format!("{bat} vs rest, {lobe}")));
            }
        } else {
            assert!(b["mainlobe"]["pvalue"].is_null() && b["sidelobe"]["pvalue"].is_null());
            assert!(
                b["reason"]
                    .as_str()
                    .unwrap()
                    .contains("at least 2 on each side"),
                "{b}"
            );
        }
        let ks = &s["individuals"][bat]["ks"];
        if ours.len() >= 2 {
            pairs.push((
                overlaps(&ours, "mainlobe_overlap"),
                overlaps(&ours, "sidelobe_overlap"),
            ));
            expect.push((ks.clone(), bat.to_string()));
        }
    }
    eprintln!(
        "{} of 6 shapes in the KS sample, {tested} individuals tested against the rest",
        sample.len()
    );
    assert!(
        between["method"]
            .as_str()
            .unwrap()
            .contains(&format!("Bonferroni over the {tested} individuals tested")),
        "{between}"
    );
    if let Some(want) = scipy_ks(&pairs) {
        for ((got, what), (d, p)) in expect.iter().zip(&want) {
            close(&got["statistic"], *d, &format!("{what}: D"));
            close(&got["pvalue"], *p, &format!("{what}: p"));
            if what.contains("vs rest") {
                close(
                    &got["pvalue_bonferroni"],
                    (p * tested as f64).min(1.0),
                    &format!("{what}: Bonferroni p"),
                );
            }
        }
        eprintln!("{} KS tests equal scipy's", want.len());
    }

    // The batch report: self-contained, its figures, and links to the cycle reports.
    let html_path = dir.join("out/batch_report.html");
    let html = std::fs::read_to_string(&html_path).expect("batch_report.html");
    for f in ["overlap_ecdf", "between_individuals"] {
        for ext in ["png", "svg"] {
            assert!(
                dir.join(format!("out/batch_figures/{f}.{ext}")).is_file(),
                "{f}.{ext}"
            );
        }
    }
    for bat in bats {
        assert!(html.contains(&format!("<tr id=\"group-{bat}\">")), "{bat}");
        assert!(
            html.contains(&format!("<tr id=\"between-{bat}\">")),
            "{bat}"
        );
        assert!(html.contains(&format!("href=\"{bat}/c1/report.html\"")));
        assert!(dir.join(format!("out/{bat}/c1/report.html")).is_file());
    }
    assert!(!html.contains("<script") && !html.contains("src=\"http"));
    #[cfg(unix)]
    {
        use common::chromium::{browser, check_screenshot, open_page, HEIGHT, WIDTH};
        if let Some(browser) = browser("the batch report in Chromium") {
            let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("batch_report.png");
            let r = open_page(&browser, &html_path, &shot);
            assert!(
                r.errors.is_empty(),
                "batch_report.html in Chromium: {:#?}",
                r.errors
            );
            assert!(
                r.dom["title"]
                    .as_str()
                    .unwrap()
                    .starts_with("pinna batch: 3 individuals, 3 cycles, 6 shapes"),
                "{}",
                r.dom
            );
            assert_eq!(
                r.dom["tables"]["groups"], 4,
                "3 individuals and pooled: {}",
                r.dom
            );
            assert_eq!(r.dom["tables"]["between"], 3, "{}", r.dom);
            let figures = 2 + usize::from(s["pooled"]["ks"]["pvalue"].is_number());
            assert_eq!(r.dom["images"], figures, "{}", r.dom);
            let differ = check_screenshot(&shot, &r.screenshot, 20_000);
            assert!(
                differ > (WIDTH * HEIGHT / 50) as usize,
                "blank page? {differ}"
            );
            println!("batch report screenshot: {} ({})", shot.display(), r.dom);
        }
    }
}
