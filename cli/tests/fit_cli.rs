//! `pinna fit` (issue 4): the per-frame JSON table with ground truth, resume, and bad
//! input — an id absent from the correspondence table, a non-finite pixel, a missing
//! calibration field (clear errors), a frame with < 3 landmarks (a reported skip).

mod common;
use common::{pinna, write_phantom};

use std::path::Path;
use std::process::Output;

fn fit(ph: &Path, obs: &Path, cal: &Path, out: &Path, extra: &[&str]) -> Output {
    pinna()
        .arg("fit")
        .arg("--ct")
        .arg(ph.join("ct.h5"))
        .arg("--observations")
        .arg(obs)
        .arg("--calibration")
        .arg(cal)
        .arg("--correspondence")
        .arg(ph.join("correspondence.csv"))
        .arg("--out")
        .arg(out)
        .args(["--antitragus-top-mm", "5", "--json"])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn fit_reports_frames_scores_truth_and_explains_bad_input() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-fit-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("fit");
    let ph = dir.join("ph");
    write_phantom(&ph, "0.4", "3");
    let obs = ph.join("observations.csv");
    let cal = ph.join("calibration.json");
    let truth = ph.join("truth.h5");
    // Scored against the truth, covariance weights: the runs below all use these.
    let scored = [
        "--truth",
        truth.to_str().unwrap(),
        "--weighting",
        "covariance",
    ];

    let o = fit(&ph, &obs, &cal, &dir.join("out"), &scored);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // a fit solves nothing acoustic, so it says nothing about the acoustic resolution
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("nodes/λ"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    for f in frames {
        for key in [
            "frame",
            "theta",
            "rms_landmarks_m",
            "smoothness",
            "truth_rms_m",
            "truth_max_m",
            "best_theta",
            "best_truth_rms_m",
        ] {
            assert!(f[key].is_number(), "frames[].{key}: {f}");
        }
        // The best θ of the sweep is at least as close to the truth as any other sweep
        // value; the chosen θ (off the sweep grid) may not be, but stays within 3×.
        let (chosen, best) = (
            f["truth_rms_m"].as_f64().unwrap(),
            f["best_truth_rms_m"].as_f64().unwrap(),
        );
        assert!(best <= 3.0 * chosen + 1e-9 && chosen < 2e-3, "{f}");
        assert!(f["truth_max_m"].as_f64().unwrap() >= chosen);
    }
    for n in 0..3 {
        assert!(dir.join(format!("out/shapes/frame_{n:02}.h5")).is_file());
        assert!(dir.join(format!("out/shapes/frame_{n:02}.vtk")).is_file());
    }
    // With each frame's rigid motion taken out first: the same table, every frame still
    // close to the truth (the rigid part is now exact, not linearised).
    let o_rigid = fit(
        &ph,
        &obs,
        &cal,
        &dir.join("out-rigid"),
        &[&scored[..], &["--separate-rigid-motion", "true"]].concat(),
    );
    assert!(
        o_rigid.status.success(),
        "{}",
        String::from_utf8_lossy(&o_rigid.stderr)
    );
    let v_rigid: serde_json::Value = serde_json::from_slice(&o_rigid.stdout).unwrap();
    let rigid = v_rigid["frames"].as_array().unwrap();
    assert_eq!(rigid.len(), 3);
    for (a, b) in rigid.iter().zip(frames) {
        let (chosen, best) = (
            a["truth_rms_m"].as_f64().unwrap(),
            a["best_truth_rms_m"].as_f64().unwrap(),
        );
        assert!(best <= 3.0 * chosen && chosen < 2e-3, "{a}");
        assert_eq!(a["landmarks_seen"], b["landmarks_seen"]);
    }
    // Rerun: same numbers, nothing refitted.
    let again = fit(&ph, &obs, &cal, &dir.join("out"), &scored);
    assert!(again.status.success());
    assert_eq!(again.stdout, o.stdout);
    assert!(!String::from_utf8_lossy(&again.stderr).contains("fitting"));

    let text = std::fs::read_to_string(&obs).unwrap();
    let edited = |name: &str, f: &dyn Fn(usize, &str) -> Option<String>| {
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .filter_map(|(i, l)| if i == 0 { Some(l.to_string()) } else { f(i, l) })
            .collect();
        let p = dir.join(name);
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
        p
    };
    // An observed id absent from the correspondence table.
    let unknown = edited("unknown.csv", &|i, l| {
        let mut c: Vec<String> = l.split(',').map(String::from).collect();
        if i == 1 {
            c[1] = "9999".into();
        }
        Some(c.join(","))
    });
    let o = fit(&ph, &unknown, &cal, &dir.join("o1"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("`9999`") && err.contains("correspondence"),
        "{err}"
    );
    // A non-finite pixel names the line and the column.
    let nan = edited("nan.csv", &|i, l| {
        let mut c: Vec<String> = l.split(',').map(String::from).collect();
        if i == 4 {
            c[3] = "NaN".into();
        }
        Some(c.join(","))
    });
    let o = fit(&ph, &nan, &cal, &dir.join("o2"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("line 5") && err.contains("yl") && err.contains("not finite"),
        "{err}"
    );
    // Frame 2 with only two landmarks: reported as skipped, the others fitted.
    let sparse = edited("sparse.csv", &|_, l| {
        (!l.starts_with("2,")).then(|| l.to_string())
    });
    let two: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("2,"))
        .take(2)
        .collect();
    let mut s = std::fs::read_to_string(&sparse).unwrap();
    for l in &two {
        s.push_str(l);
        s.push('\n');
    }
    std::fs::write(&sparse, s).unwrap();
    let o = fit(&ph, &sparse, &cal, &dir.join("o3"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f2 = &v["frames"][2];
    assert_eq!(f2["landmarks_seen"], two.len());
    assert!(
        f2["skipped"].as_str().unwrap().contains("at least 3"),
        "{f2}"
    );
    assert!(v["frames"][1]["theta"].as_f64().unwrap() > 0.0);
    // A calibration without the right camera's distortion names the field.
    let mut c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cal).unwrap()).unwrap();
    c["right"].as_object_mut().unwrap().remove("dist");
    let bad_cal = dir.join("bad_cal.json");
    std::fs::write(&bad_cal, c.to_string()).unwrap();
    let o = fit(&ph, &obs, &bad_cal, &dir.join("o4"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("dist") && err.contains("bad_cal.json"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--theta discrepancy` and `--theta upre` (θ from the stereo error model): each
/// frame's noise RMS √(tr Σ / m) equals the one computed here from `pinna stereo
/// triangulate` on that frame's pixels; the discrepancy θ puts the landmark RMS on it
/// (or is the sweep's lowest θ, already below it); τ large gives the lowest θ
/// everywhere, τ tiny cannot be met and is refused; the predictive-risk θ is at the
/// least risk of its sweep.
#[test]
fn noise_model_rules_choose_theta_from_the_landmark_misfit() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-fit-noise-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("fit-noise");
    let ph = dir.join("ph");
    let o = pinna()
        .args(["phantom", "--voxel-mm", "0.4", "--instants", "3", "--out"])
        .arg(&ph)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (obs, cal) = (ph.join("observations.csv"), ph.join("calibration.json"));
    let truth = ph.join("truth.h5");
    let run = |out: &str, extra: &[&str]| {
        let args = [&["--truth", truth.to_str().unwrap()][..], extra].concat();
        fit(&ph, &obs, &cal, &dir.join(out), &args)
    };
    let frames_of = |o: &Output| -> Vec<serde_json::Value> {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["frames"].as_array().unwrap().clone()
    };
    // √(mean tr Σᵢ) per frame from the triangulated covariances (rotation invariant).
    let text = std::fs::read_to_string(&obs).unwrap();
    let seen_ids: std::collections::HashSet<String> =
        std::fs::read_to_string(ph.join("correspondence.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().trim().to_string())
            .collect();
    let noise_of = |frame: usize| -> f64 {
        let rows: Vec<&str> = text
            .lines()
            .skip(1)
            .filter(|l| l.split(',').next().unwrap().parse::<usize>().unwrap() == frame)
            .filter(|l| seen_ids.contains(l.split(',').nth(1).unwrap()))
            .collect();
        let px = dir.join(format!("px{frame}.csv"));
        let body: Vec<String> = rows
            .iter()
            .map(|l| l.split_once(',').unwrap().1.to_string())
            .collect();
        std::fs::write(&px, format!("id,xl,yl,xr,yr\n{}\n", body.join("\n"))).unwrap();
        let o = pinna()
            .args(["stereo", "triangulate", "--json", "--calibration"])
            .arg(&cal)
            .arg("--pixels")
            .arg(&px)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let pts = v["points"].as_array().unwrap();
        let trace: f64 = pts
            .iter()
            .map(|p| {
                (0..3)
                    .map(|a| p["cov"][a][a].as_f64().unwrap())
                    .sum::<f64>()
            })
            .sum();
        (trace / pts.len() as f64).sqrt()
    };

    let disc = frames_of(&run("disc", &["--theta", "discrepancy"]));
    assert_eq!(disc.len(), 3);
    for f in &disc {
        let noise = f["noise_rms_m"].as_f64().unwrap();
        let expected = noise_of(f["frame"].as_u64().unwrap() as usize);
        assert!(
            (noise / expected - 1.0).abs() < 1e-9,
            "{noise} vs {expected}: {f}"
        );
        let (theta, rms) = (
            f["theta"].as_f64().unwrap(),
            f["rms_landmarks_m"].as_f64().unwrap(),
        );
        // (1e-12: the two sides went through different square roots.)
        let at_end = f["theta_at_sweep_end"].as_bool().unwrap();
        let rigid = f["rigid"].as_bool().unwrap();
        assert!(f["rigid_truth_rms_m"].as_f64().unwrap() > 0.0, "{f}");
        assert_eq!(at_end, theta == 1e-3, "{f}");
        if rigid {
            // Issue 15: the rigid fit already meets the bound: θ → 0 is chosen.
            assert_eq!(theta, 0.0, "{f}");
            assert!(rms <= noise * (1.0 + 1e-12), "{f}");
        } else if at_end {
            assert!(rms <= noise * (1.0 + 1e-12), "{f}");
        } else {
            assert!(
                rms <= noise * (1.0 + 1e-12) && rms > noise * (1.0 - 1e-6),
                "{f}"
            );
        }
    }
    for f in frames_of(&run(
        "disc-loose",
        &["--theta", "discrepancy", "--discrepancy-tau", "1e6"],
    )) {
        // Any misfit meets a bound of 10⁶ tr Σ: the least deformed fit, the rigid one.
        assert_eq!(f["theta"].as_f64().unwrap(), 0.0, "{f}");
        assert!(f["rigid"].as_bool().unwrap(), "{f}");
    }
    // Up to θ = 10⁻² the fit is nearly rigid: its misfit stays near tr Σ, far above
    // 10⁻³ tr Σ.
    let o = run(
        "disc-tight",
        &[
            "--theta",
            "discrepancy",
            "--discrepancy-tau",
            "1e-3",
            "--theta-range",
            "1e-3,1e-2",
        ],
    );
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("discrepancy rule") && e.contains("cannot be matched"),
        "{e}"
    );
    assert!(!dir.join("disc-tight/fit.json").exists());
    let o = run(
        "disc-bad",
        &["--theta", "discrepancy", "--discrepancy-tau=0"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("discrepancy_tau"));

    for f in frames_of(&run("upre", &["--theta", "upre"])) {
        let n = f["frame"].as_u64().unwrap();
        let task: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("upre/tasks/fit_f{n:03}.json"))).unwrap(),
        )
        .unwrap();
        let curve = &task["record"]["curve"];
        let thetas: Vec<f64> = serde_json::from_value(curve["thetas"].clone()).unwrap();
        let risk: Vec<f64> = serde_json::from_value(curve["predictive_risk_m2"].clone()).unwrap();
        // risk − misfit = 2 tr(A(θ)Σ) − tr Σ: the fit's degrees of freedom spent on the
        // noise grow with θ, from the rigid modes' share (tr(AΣ) > 0) towards
        // interpolation (A → I, so → +tr Σ), with tr Σ = m·noise_rms².
        let rms: Vec<f64> = serde_json::from_value(curve["rms_landmarks_m"].clone()).unwrap();
        let m = f["landmarks_seen"].as_f64().unwrap();
        let trace = m * f["noise_rms_m"].as_f64().unwrap().powi(2);
        let dof: Vec<f64> = risk.iter().zip(&rms).map(|(r, e)| r - m * e * e).collect();
        assert!(
            dof.windows(2).all(|w| w[1] >= w[0] - 1e-12 * trace),
            "{dof:?}"
        );
        assert!(
            dof[0] > -trace && dof[0] < 0.0,
            "{} vs tr Σ {trace}",
            dof[0]
        );
        assert!(
            *dof.last().unwrap() > 0.9 * trace,
            "{dof:?} vs tr Σ {trace}"
        );
        let i = (0..risk.len())
            .min_by(|&a, &b| risk[a].total_cmp(&risk[b]))
            .unwrap();
        let theta = f["theta"].as_f64().unwrap();
        if f["rigid"].as_bool().unwrap() {
            // The rigid fit's estimated risk is at most the sweep's least.
            assert_eq!(theta, 0.0, "{f}");
            continue;
        }
        let (lo, hi) = (
            thetas[i.saturating_sub(1)],
            thetas[(i + 1).min(thetas.len() - 1)],
        );
        assert!(theta >= lo && theta <= hi, "θ {theta} outside [{lo}, {hi}]");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 15: the joint fit of a cycle (`--theta joint`). On a 0.4 mm phantom of 9
/// instants it is closer to the true shapes, on the mean over the cycle, than the
/// per-frame predictive-risk fit with the same registration; and on a phantom whose
/// cycle has no deformation (head motion and stereo noise only) the evidence weights
/// the strain energy over 100× more than on the deformed cycle, so every frame is
/// fitted nearly rigidly: its strain energy above the antitragus is below 1 % of the
/// deformed cycle's mean, and the cycle is closer to the truth than the rigid fits.
/// (The exact rigid end of the α range was not chosen there: α/α₀ ≈ 10³, not 10⁸.)
#[test]
fn joint_fit_beats_the_per_frame_fit_and_fits_an_undeformed_cycle_nearly_rigidly() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-fit-joint-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("fit-joint");
    let frames_of = |o: &Output| -> Vec<serde_json::Value> {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["frames"].as_array().unwrap().clone()
    };
    let mean = |f: &[serde_json::Value], key: &str| {
        f.iter().map(|r| r[key].as_f64().unwrap()).sum::<f64>() / f.len() as f64
    };
    let mut deformed: Option<(f64, f64)> = None; // (α, mean strain energy)
    for (name, scale) in [("deformed", 1.0), ("undeformed", 0.0)] {
        let ph = dir.join(name);
        let p = validation::phantom::generate(&validation::phantom::PhantomParams {
            voxel_size_m: 0.4e-3,
            seed: 3,
            deformation_scale: scale,
            ..Default::default()
        })
        .unwrap();
        validation::phantom::output::write(&p, &ph).unwrap();
        let (obs, cal) = (ph.join("observations.csv"), ph.join("calibration.json"));
        let truth = ph.join("truth.h5");
        let run = |out: &str, theta: &str| {
            let mut args = vec![
                "--truth",
                truth.to_str().unwrap(),
                "--registration",
                "weighted",
                "--theta",
            ];
            // "joint-first": the joint fit of issue 15's first round (linearised rigid
            // motion, one α for the cycle).
            match theta {
                "joint-first" => args.extend([
                    "joint",
                    "--joint-motion",
                    "linearised",
                    "--joint-alpha",
                    "shared",
                ]),
                _ => args.push(theta),
            }
            frames_of(&fit(
                &ph,
                &obs,
                &cal,
                &dir.join(format!("{name}-{out}")),
                &args,
            ))
        };
        let joint = run("joint", "joint");
        assert_eq!(joint.len(), 9);
        let summary = &joint[0]["joint"];
        assert!(summary["seconds"].as_f64().unwrap() >= 0.0, "{summary}");
        let per_frame = run("upre", "upre");
        let (j, u) = (mean(&joint, "truth_rms_m"), mean(&per_frame, "truth_rms_m"));
        eprintln!(
            "{name}: mean truth RMS joint {:.3} mm, upre {:.3} mm, rigid {:.3} mm; joint {summary}",
            j * 1e3,
            u * 1e3,
            mean(&per_frame, "rigid_truth_rms_m") * 1e3
        );
        let alpha = summary["alpha"].as_f64().unwrap();
        if scale > 0.0 {
            assert!(j < u, "joint {j} vs per-frame {u}");
            // Moving frames and one α per instant (the defaults) beat the first round's
            // joint fit on the truth.
            let first = run("joint-first", "joint-first");
            let f = mean(&first, "truth_rms_m");
            eprintln!("deformed: first-round joint {:.3} mm", f * 1e3);
            assert!(j < f, "joint {j} vs first-round joint {f}");
            deformed = Some((alpha, mean(&joint, "smoothness")));
        } else {
            let (alpha_deformed, energy_deformed) = deformed.unwrap();
            let rigid = joint
                .iter()
                .filter(|f| f["rigid"].as_bool().unwrap())
                .count();
            // The summary α is not asserted here: on an undeformed cycle the evidence is
            // nearly flat in the per-instant α (the data carry no strain). Before the
            // search's least gain (`JointParams::min_gain`) a 10⁻¹⁴ change of the data,
            // as another CPU rounds, moved the search to α from 8e10 to 5e15 and once to
            // a mode with the strain 2.4 % of the deformed cycle's (CI, stop 22); it now
            // gives the same α_t for perturbations of 10⁻¹⁴ to 10⁻¹². What must hold is
            // the fit: nearly no strain, closer than rigid.
            eprintln!(
                "undeformed: {rigid} of 9 instants fitted rigidly (R); α {alpha:.3e} (deformed cycle {alpha_deformed:.3e})"
            );
            for f in &joint {
                let e = f["smoothness"].as_f64().unwrap();
                assert!(e < 0.01 * energy_deformed, "{e} vs {energy_deformed}: {f}");
            }
            assert!(j < mean(&per_frame, "rigid_truth_rms_m"), "{j}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 15: `--antitragus-top-mm auto` (the plane sweep) works on 0.3 mm phantoms,
/// where the marching-cubes surface of the wall falls into fragments (the sweep then
/// runs on the mesh's voxel faces), and a bad height is refused naming the flag.
#[test]
fn fit_finds_the_antitragus_on_a_coarse_phantom() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-fit-antitragus-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("fit-antitragus");
    let ph = dir.join("ph");
    let o = pinna()
        .args(["phantom", "--voxel-mm", "0.3", "--instants", "2", "--out"])
        .arg(&ph)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = |height: &str| {
        pinna()
            .arg("fit")
            .arg("--ct")
            .arg(ph.join("ct.h5"))
            .arg("--observations")
            .arg(ph.join("observations.csv"))
            .arg("--calibration")
            .arg(ph.join("calibration.json"))
            .arg("--correspondence")
            .arg(ph.join("correspondence.csv"))
            .arg("--out")
            .arg(dir.join(format!("out-{height}")))
            .args(["--antitragus-top-mm", height, "--json"])
            .output()
            .unwrap()
    };
    let o = run("auto");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for f in v["frames"].as_array().unwrap() {
        assert!(f["smoothness"].as_f64().unwrap().is_finite(), "{f}");
    }
    let o = run("high");
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--antitragus-top-mm"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
