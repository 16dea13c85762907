//! `pinna cycle` config errors (named key and fix, before any computation) and
//! `pinna batch`: two shards run separately (1 thread) + collect equal one unsharded run
//! (3 threads), a rerun repeats no finished task, and the Slurm script is valid bash
//! (cli/tests/slurm_cli.rs runs it on a real scheduler).

mod common;
use common::pinna;

use std::path::{Path, PathBuf};

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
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
    let rows = |summary: &serde_json::Value| -> Vec<(String, serde_json::Value)> {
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
    };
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
