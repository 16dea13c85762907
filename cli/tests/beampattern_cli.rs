//! `pinna beampattern` (issue 5) as a user runs it: one grid per frequency, SOFA plus
//! OpenEXR gain maps, the JSON report; a source inside tissue is refused with no output.

mod common;
use common::{pinna, require_python};
use num_complex::Complex64;
use std::path::Path;

/// A 3 × 3 × 3 block of 1 mm hex elements written as a shape file.
fn block_shape(path: &Path) {
    common::block_shape(path, 1e-3);
}

#[test]
fn beampattern_writes_sofa_and_gain_maps_on_one_grid_per_frequency() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-bp-cli-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("bp-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let shape = dir.join("block.h5");
    block_shape(&shape);
    let out = dir.join("bp.sofa");
    let run = |source: &str, out: &std::path::Path| {
        pinna()
            .args(["beampattern", "--shape"])
            .arg(&shape)
            .args(["--source", source, "--freqs", "40e3,80e3", "--ppw", "6"])
            .args(["--dir-step", "30", "--quiet", "--json", "--out"])
            .arg(out)
            .arg("--exr-dir")
            .arg(dir.join("maps"))
            .output()
            .unwrap()
    };
    let o = run("0.0015,0.0015,0.006", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let solves = v["solves"].as_array().unwrap();
    assert_eq!(solves.len(), 2);
    // h = λ_f / ppw for each frequency: the 40 kHz grid is twice as coarse.
    let h: Vec<f64> = solves.iter().map(|s| s["h_m"].as_f64().unwrap()).collect();
    assert!((h[0] - 343.0 / 40e3 / 6.0).abs() < 1e-12 && (h[1] - 343.0 / 80e3 / 6.0).abs() < 1e-12);
    assert!(out.exists());
    let maps: Vec<std::path::PathBuf> = v["gain_maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().into())
        .collect();
    assert_eq!(maps.len(), 2);
    assert!(maps[0].ends_with("bp_40000Hz.exr") && maps[1].ends_with("bp_80000Hz.exr"));
    for m in &maps {
        assert_eq!(&std::fs::read(m).unwrap()[..4], &[0x76, 0x2f, 0x31, 0x01]);
    }
    gain_maps_match_the_sofa_in_openexr(&out, &maps);
    // A source inside the block: an error naming the cause, exit ≠ 0, no file.
    let bad = dir.join("bad.sofa");
    let o = run("0.0015,0.0015,0.0015", &bad);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("inside tissue"), "{err}");
    assert!(!bad.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--max-grid-mm` caps the spacing of the frequencies whose λ/ppw is coarser, and the
/// JSON's `resolution` reports the least nodes per wavelength and the largest spacing
/// with the verdict (not validated here: 6 nodes/λ).
#[test]
fn a_spacing_cap_refines_the_lower_frequency_and_is_reported() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-bp-cap-")
        .tempdir()
        .unwrap();
    let shape = dir_tmp.path().join("block.h5");
    block_shape(&shape);
    // the block with the monopole above it; `extra` are the flags under test
    let run = |extra: &[&str], out: &str| {
        pinna()
            .args(["beampattern", "--shape"])
            .arg(&shape)
            .args(["--source", "0.0015,0.0015,0.006"])
            .args(extra)
            .arg("--out")
            .arg(dir_tmp.path().join(out))
            .output()
            .unwrap()
    };
    let o = run(
        &[
            "--freqs",
            "40e3,80e3",
            "--ppw",
            "6",
            "--max-grid-mm",
            "1.0",
            "--dir-step",
            "30",
            "--quiet",
            "--json",
        ],
        "bp.h5",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let h: Vec<f64> = v["solves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["h_m"].as_f64().unwrap())
        .collect();
    // λ/6 is 1.43 mm at 40 kHz (capped to 1 mm) and 0.71 mm at 80 kHz (kept)
    assert!((h[0] - 1e-3).abs() < 1e-12, "{h:?}");
    assert!((h[1] - 343.0 / 80e3 / 6.0).abs() < 1e-12, "{h:?}");
    let r = &v["resolution"];
    assert_eq!(r["nodes_per_wavelength"].as_f64(), Some(6.0));
    assert!(
        (r["spacing_mm"].as_f64().unwrap() - 1.0).abs() < 1e-9,
        "{r}"
    );
    assert_eq!(r["validated_on_ear_geometry"].as_bool(), Some(false));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("warning: 6 nodes/λ, spacing ≤ 1.000 mm"),
        "{stderr}"
    );
    // metres for millimetres are named
    let o = run(&["--max-grid-mm", "0.0003"], "bad.h5");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--max-grid-mm") && err.contains("metres"),
        "{err}"
    );
}

/// The peer check of the gain maps: python's `OpenEXR` (the reference implementation's
/// bindings) opens each map, and every pixel of `Y` equals |u∞|/max computed by h5py
/// from the SOFA file of the same run (`ReceiverPosition` rows in degrees, `Data.Real` /
/// `Data.Imag` [M × R × N]), with the image's top row at +90° elevation and its left
/// column at −180° azimuth; `gain_db` = 20 log10(Y). Both are f32 roundings of one f64
/// value, so they must agree to f32 precision (2⁻²⁴ ≈ 6e-8 relative; 1e-6 allowed).
fn gain_maps_match_the_sofa_in_openexr(sofa: &std::path::Path, maps: &[std::path::PathBuf]) {
    if !require_python(&["OpenEXR", "h5py", "numpy"], "the OpenEXR peer check") {
        return;
    }
    let script = r#"
import sys, h5py, numpy as np, OpenEXR
sofa, maps = sys.argv[1], sys.argv[2:]
with h5py.File(sofa, "r") as f:
    rp = f["ReceiverPosition"][:]
    freqs = f["N"][:]
    u = f["Data.Real"][0] + 1j * f["Data.Imag"][0]          # [R, N]
assert len(maps) == len(freqs), (maps, freqs)
az = np.unique(np.round(rp[:, 0], 9))                        # increasing, degrees
el = np.unique(np.round(rp[:, 1], 9))[::-1]                  # +90 first: top row
assert len(az) * len(el) == rp.shape[0], "not a full lattice"
assert az[0] == -180.0 and el[0] == 90.0 and el[-1] == -90.0, (az, el)
col = np.searchsorted(az, np.round(rp[:, 0], 9))
row = np.searchsorted(-el, -np.round(rp[:, 1], 9))
worst_y = worst_db = 0.0
for fi, path in enumerate(maps):
    assert path.endswith("_%.0fHz.exr" % freqs[fi]), (path, freqs[fi])
    part = OpenEXR.File(path, separate_channels=True).parts[0]
    ch = part.channels
    assert sorted(ch.keys()) == ["Y", "gain_db"], list(ch.keys())
    assert (part.width(), part.height()) == (len(az), len(el)), (part.width(), part.height())
    y, db = ch["Y"].pixels, ch["gain_db"].pixels
    assert y.dtype == np.float32 and db.dtype == np.float32, (y.dtype, db.dtype)
    assert y.shape == (len(el), len(az)), y.shape
    mag = np.abs(u[:, fi])
    want = mag / mag.max()
    got = y[row, col].astype(np.float64)
    rel = np.abs(got - want) / want
    worst_y = max(worst_y, rel.max())
    assert rel.max() < 1e-6, ("Y", path, rel.max(), np.argmax(rel))
    want_db = 20 * np.log10(want)
    err_db = np.abs(db[row, col].astype(np.float64) - want_db) / np.maximum(np.abs(want_db), 1.0)
    worst_db = max(worst_db, err_db.max())
    assert err_db.max() < 1e-6, ("gain_db", path, err_db.max())
    # the peak pixel is exactly 1 and sits where the SOFA's loudest direction is
    i = np.argmax(mag)
    assert y[row[i], col[i]] == 1.0
print("OpenEXR vs SOFA: %d maps %dx%d, max relative Y error %.2e, max gain_db error %.2e" %
      (len(maps), len(az), len(el), worst_y, worst_db))
"#;
    let p = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(sofa)
        .args(maps)
        .output()
        .unwrap();
    assert!(
        p.status.success(),
        "OpenEXR peer check: {}{}",
        String::from_utf8_lossy(&p.stdout),
        String::from_utf8_lossy(&p.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&p.stdout).trim());
}

/// A temporary folder with the block shape; the folder goes when the guard is dropped.
fn block_dir(name: &str) -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let tmp = tempfile::Builder::new()
        .prefix(&format!("pinna-bp-{name}-"))
        .tempdir()
        .unwrap();
    let dir = tmp.path().to_path_buf();
    let shape = dir.join("block.h5");
    block_shape(&shape);
    (tmp, dir, shape)
}

/// `pinna beampattern` on `shape` with the direction step 30° and `args`, into `out`.
fn beampattern(shape: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    pinna()
        .args(["beampattern", "--shape"])
        .arg(shape)
        .args(["--dir-step", "30", "--quiet", "--json", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// As [`beampattern`], which must succeed; its JSON report.
fn solved(shape: &Path, out: &Path, args: &[&str]) -> serde_json::Value {
    let o = beampattern(shape, out, args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The numbers of a JSON array.
fn numbers(v: &serde_json::Value) -> Vec<f64> {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("{v} is not an array"));
    a.iter().map(|c| c.as_f64().unwrap()).collect()
}

/// The far field of a run: directions `[azimuth °, elevation °]` and u∞ at frequency 0.
fn far_field(sofa: &Path) -> (Vec<[f64; 2]>, Vec<Complex64>) {
    let bp = acoustics::sofa::read_sofa(sofa, u64::MAX).unwrap();
    let dirs = bp
        .directions_rad
        .iter()
        .map(|d| [d[0].to_degrees(), d[1].to_degrees()])
        .collect();
    (dirs, bp.at_frequency(0).to_vec())
}

/// Index of the direction (azimuth, elevation) in degrees, azimuth taken modulo 360°.
fn find(dirs: &[[f64; 2]], az: f64, el: f64) -> usize {
    let wrap = |a: f64| (a + 540.0).rem_euclid(360.0) - 180.0;
    dirs.iter()
        .position(|d| (wrap(d[0]) - wrap(az)).abs() < 1e-6 && (d[1] - el).abs() < 1e-6)
        .unwrap_or_else(|| panic!("direction ({az}, {el}) missing"))
}

/// A rigid patch over the whole top face of the block (centre (1.5, 1.5, 3) mm, velocity
/// +z): the far field is loudest upwards, symmetric under x → 3 mm − x and y → 3 mm − y,
/// and the staircase flux is V times the staircase top's area.
#[test]
fn a_patch_on_the_top_face_radiates_upwards_and_symmetrically() {
    let (_dir_tmp, dir, shape) = block_dir("patch-top");
    let out = dir.join("top.sofa");
    let v = solved(
        &shape,
        &out,
        &[
            "--patch-centre=0.0015,0.0015,0.003",
            "--patch-radius=0.0028",
            "--patch-velocity=0,0,1",
            "--freqs=40e3",
            "--ppw=10",
        ],
    );
    assert_eq!(v["source"]["kind"], "patch");
    assert_eq!(v["source"]["radius_m"], 0.0028);
    assert_eq!(numbers(&v["source"]["velocity"]), [0.0, 0.0, 1.0]);
    let s = &v["solves"][0];
    let h = s["h_m"].as_f64().unwrap();
    let (n, o3) = (numbers(&s["grid_cells"]), numbers(&s["grid_origin_m"]));
    // The grid (h = λ/10 = 0.8575 mm, the block 3.5 cells wide, padded to an even count)
    // is mirror-symmetric about the block's centre in x and y, so the discrete problem is
    // too: what remains is rounding, which the Krylov solve (relative residual ≤ 1e-6)
    // cannot amplify beyond its tolerance. 1e-6 of the peak is allowed (measured ~2e-9).
    for a in 0..2 {
        let centre = o3[a] + h * n[a] / 2.0;
        assert!(
            (centre - 1.5e-3).abs() < 1e-12,
            "axis {a}: grid centre {centre}"
        );
    }
    // The conservative voxelisation makes every cell the block touches tissue: the
    // staircase spans cells floor((0 − o)/h) ..= floor((3 mm − o)/h) on each axis. The
    // ball of 2.8 mm reaches all 4 × 4 quadrature points of every top face and no point
    // of the bottom face (side faces carry no flux: V ⊥ their normals), so the flux is
    // V_z times the staircase top's area.
    let cells = |a: usize| {
        let lo = ((0.0 - o3[a]) / h).floor();
        (lo, ((3e-3 - o3[a]) / h).floor() + 1.0 - lo)
    };
    let (z_bottom, z_top) = (
        o3[2] + cells(2).0 * h,
        o3[2] + (cells(2).0 + cells(2).1) * h,
    );
    let half = cells(0).1 * h / 2.0 - h / 8.0; // farthest quadrature point from the axis
    assert!((2.0 * half * half + (z_top - 3e-3).powi(2)).sqrt() < 2.8e-3);
    assert!(3e-3 - z_bottom > 2.8e-3);
    let area = cells(0).1 * cells(1).1 * h * h;
    assert_eq!(s["patch_faces"].as_f64(), Some(cells(0).1 * cells(1).1));
    let flux = s["patch_flux"].as_f64().unwrap();
    assert!(
        (flux - area).abs() < 1e-12 * area,
        "flux {flux} vs staircase top {area} m²"
    );

    // The SOFA file says what radiated (EmitterPosition is the patch centre).
    let sofa = deform::hdf5_file::open(&out).unwrap();
    let source_type = sofa.attr("SourceType").unwrap();
    let source_type = source_type
        .read_scalar::<hdf5::types::FixedAscii<1024>>()
        .unwrap();
    assert!(
        source_type.as_str().contains("rigid velocity patch")
            && source_type
                .as_str()
                .contains("within 0.0028 m of EmitterPosition"),
        "{}",
        source_type.as_str()
    );
    drop(sofa);
    let (dirs, u) = far_field(&out);
    let peak = u.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let loudest = (0..u.len()).max_by(|&a, &b| u[a].norm().total_cmp(&u[b].norm()));
    let loudest = dirs[loudest.unwrap()];
    assert!(loudest[1] > 0.0, "loudest direction {loudest:?}");
    let (up, down) = (
        u[find(&dirs, 0.0, 90.0)].norm(),
        u[find(&dirs, 0.0, -90.0)].norm(),
    );
    assert!(up > 1.2 * down, "up {up} vs down {down}");
    // Mirror x → 2c − x maps direction (az, el) to (180° − az, el); y → 2c − y to (−az,
    // el). With the far field's origin at 0, not at the centre c = 1.5 mm, a mirrored
    // field satisfies u∞(mirrored x̂) = e^{2ik c x̂_a} u∞(x̂) (e^{−ik x̂·y} kernel).
    let k = 2.0 * std::f64::consts::PI * 40e3 / 343.0;
    let mut worst: f64 = 0.0;
    for (i, d) in dirs.iter().enumerate() {
        let (az, el) = (d[0].to_radians(), d[1].to_radians());
        let xh = [el.cos() * az.cos(), el.cos() * az.sin()];
        for (a, mirrored) in [(0, 180.0 - d[0]), (1, -d[0])] {
            let j = find(&dirs, mirrored, d[1]);
            let phase = Complex64::from_polar(1.0, 2.0 * k * 1.5e-3 * xh[a]);
            worst = worst.max((u[j] - phase * u[i]).norm() / peak);
        }
    }
    assert!(worst < 1e-6, "mirror asymmetry {worst:.2e} of the peak");
    eprintln!(
        "top patch: flux {flux:.4e} m² (= staircase top), up/down {:.3}, mirror asymmetry {worst:.1e}",
        up / down
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Physics of the patch source against the monopole. With ν the normal into the air, the
/// patch's weak form adds −∮ g φ ds (g = ∂u/∂ν = V·ν), the monopole's +φ(x₀): a patch is
/// the surface source −g δ_S, so u_patch(x) = −∮ g(y) G(x, y) ds(y), G the field of a
/// unit monopole at y beside the rigid block. A patch small against λ is therefore a
/// monopole of strength −Q, Q = ∮ g ds its volume flux: u∞_patch ≈ −Q u∞_monopole.
/// Here at 20 kHz (λ = 17 mm, h = λ/12 = 1.43 mm) a ball of 1.2 mm around P = (1.5, 1.5,
/// 4.5) mm in the air above the block selects part of the top face (k·size ≲ 0.5), and
/// the monopole sits at P itself, about one cell above the face (same reference point,
/// so the same grid). The neglected terms are O((k·size)²) in amplitude and, for the
/// monopole's height d above the face, a phase below k·d ≈ 17° (the face's image
/// cancels its first order): allowed 5 % and 10° (measured ≈ 2 % and 7°).
#[test]
fn a_small_patch_radiates_as_a_monopole_of_minus_its_flux() {
    let (_dir_tmp, dir, shape) = block_dir("patch-monopole");
    let (patch_out, mono_out) = (dir.join("patch.sofa"), dir.join("monopole.sofa"));
    let p = "0.0015,0.0015,0.0045";
    let vp = solved(
        &shape,
        &patch_out,
        &[
            &format!("--patch-centre={p}"),
            "--patch-radius=0.0012",
            "--patch-velocity=0,0,1",
            "--freqs=20e3",
            "--ppw=12",
        ],
    );
    let vm = solved(
        &shape,
        &mono_out,
        // the same (staircase) boundary as the patch, so the same grid and geometry
        &[
            &format!("--source={p}"),
            "--freqs=20e3",
            "--ppw=12",
            "--boundary=staircase",
        ],
    );
    assert_eq!(vm["source"]["kind"], "monopole");
    assert_eq!(
        numbers(&vm["source"]["position_m"]),
        [0.0015, 0.0015, 0.0045]
    );
    let (sp, sm) = (&vp["solves"][0], &vm["solves"][0]);
    assert_eq!(sp["grid_origin_m"], sm["grid_origin_m"]);
    assert_eq!(sp["grid_cells"], sm["grid_cells"]);
    let q = sp["patch_flux"].as_f64().unwrap();
    let h = sp["h_m"].as_f64().unwrap();
    // Velocity +z on upward faces only: 0 < Q ≤ (faces) h².
    let faces = sp["patch_faces"].as_f64().unwrap();
    assert!(q > 0.0 && q <= faces * h * h * (1.0 + 1e-12), "flux {q}");
    let (dirs, up) = far_field(&patch_out);
    let (_, um) = far_field(&mono_out);
    let (mut worst_amp, mut worst_phase): (f64, f64) = (0.0, 0.0);
    for (d, (a, b)) in dirs.iter().zip(up.iter().zip(&um)) {
        let r = a / (-q * b);
        worst_amp = worst_amp.max((r.norm() - 1.0).abs());
        worst_phase = worst_phase.max(r.arg().to_degrees().abs());
        assert!(
            (r.norm() - 1.0).abs() < 0.05 && r.arg().to_degrees().abs() < 10.0,
            "direction {d:?}: u∞ patch / (−Q u∞ monopole) = {r}"
        );
    }
    eprintln!(
        "small patch vs monopole: Q = {q:.4e} m², |ratio − 1| ≤ {worst_amp:.3}, |phase| ≤ {worst_phase:.1}°"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A patch ball that touches no surface, or a source given twice or badly: exit ≠ 0, a
/// message naming the cause, no output file.
#[test]
fn bad_patches_are_refused_without_output() {
    let (_dir_tmp, dir, shape) = block_dir("patch-bad");
    let out = dir.join("bad.sofa");
    let refused = |args: &[&str], code: Option<i32>, says: &str| {
        let mut all = args.to_vec();
        all.extend(["--freqs=40e3", "--ppw=6"]);
        let o = beampattern(&shape, &out, &all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{args:?}: {err}");
        if code.is_some() {
            assert_eq!(o.status.code(), code, "{args:?}: {err}");
        }
        assert!(!out.exists());
    };
    // In the air 5 mm above the block: nothing within 0.5 mm.
    refused(
        &[
            "--patch-centre=0.0015,0.0015,0.008",
            "--patch-radius=0.0005",
            "--patch-velocity=0,0,1",
        ],
        Some(1),
        "velocity patch of radius 5.000e-4 m around (1.500000e-3, 1.500000e-3, 8.000000e-3) m",
    );
    // Both kinds of source, neither, a patch without its radius: usage errors (exit 2).
    let patch = [
        "--patch-centre=0.0015,0.0015,0.003",
        "--patch-radius=0.002",
        "--patch-velocity=0,0,1",
    ];
    let both = ["--source=0.0015,0.0015,0.006", patch[0], patch[1], patch[2]];
    refused(&both, Some(2), "cannot be used with");
    refused(&[], Some(2), "required arguments were not provided");
    refused(&[patch[0], patch[2]], Some(2), "--patch-radius");
    // Bad numbers, each named.
    for (option, value, says) in [
        ("--patch-radius", "0", "--patch-radius 0:"),
        ("--patch-radius", "-1e-3", "--patch-radius -0.001:"),
        ("--patch-radius", "NaN", "--patch-radius NaN:"),
        ("--patch-velocity", "0,0,0", "--patch-velocity 0,0,0:"),
        ("--patch-velocity", "0,inf,1", "--patch-velocity 0,inf,1:"),
        (
            "--patch-centre",
            "0.0015,nan,0.003",
            "--patch-centre 0.0015,nan,0.003:",
        ),
    ] {
        let args: Vec<String> = patch
            .iter()
            .map(|a| match a.split_once('=') {
                Some((o, _)) if o == option => format!("{o}={value}"),
                _ => a.to_string(),
            })
            .collect();
        refused(
            &args.iter().map(|a| a.as_str()).collect::<Vec<_>>(),
            Some(1),
            says,
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--krylov` picks the method: IDR(4) (default), BiCGStab and FGMRES(20) solve the same
/// discrete problem to the same tolerance (1e-6), so their far fields agree to far below
/// the discretisation error (max relative difference < 1e-4 over the directions); the
/// report names the method; an unknown or zero-sized method is refused by the parser
/// (exit 2) with no output.
#[test]
fn the_krylov_method_is_chosen_and_reported() {
    let (_dir_tmp, dir, shape) = block_dir("krylov");
    let source = "--source=0.0015,0.0015,0.0045";
    let run = |name: &str, krylov: Option<&str>| {
        let out = dir.join(format!("{name}.sofa"));
        let mut args = vec![source, "--freqs=40e3", "--ppw=8"];
        let option = krylov.map(|k| format!("--krylov={k}"));
        if let Some(o) = &option {
            args.push(o);
        }
        let report = solved(&shape, &out, &args);
        (report, far_field(&out).1)
    };
    let (default, reference) = run("default", None);
    assert_eq!(default["krylov"], "IDR(4)");
    for (krylov, name) in [("bicgstab", "BiCGStab"), ("fgmres20", "FGMRES(20)")] {
        let (report, field) = run(krylov, Some(krylov));
        assert_eq!(report["krylov"], name);
        let scale = reference.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let worst = field
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).norm() / scale)
            .fold(0.0, f64::max);
        eprintln!("{name} vs IDR(4): max relative far-field difference {worst:.1e}");
        assert!(worst < 1e-4, "{name}: {worst}");
    }
    let out = dir.join("refused.sofa");
    for bad in ["idr0", "gmres", "fgmres", "bicgstab2"] {
        let o = beampattern(
            &shape,
            &out,
            &[
                source,
                "--freqs=40e3",
                "--ppw=8",
                &format!("--krylov={bad}"),
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("expected idrS"), "{bad}: {err}");
        assert!(!out.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
