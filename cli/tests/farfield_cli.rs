//! `pinna beampattern --keep-farfield` and `pinna farfield` (issue 16, item 4) as a user
//! runs them: a solution stored once, re-evaluated on the same grid (bitwise the stored
//! beampattern), on a HEALPix grid (the direct sum of the stored far field, and a fresh
//! `pinna beampattern --healpix` solve) and on a SOFA file's measured grid; bad input is
//! refused naming the file or flag, with exit ≠ 0 and no output.

mod common;
use common::{pinna, require_python};
use num_complex::Complex64;
use std::path::Path;

/// A 3 × 3 × 3 block of 1 mm hex elements written as a shape file.
fn block_shape(path: &Path) {
    common::block_shape(path, 1e-3);
}

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn tmpdir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-ff-{name}-"))
        .tempdir()
        .unwrap()
}

const SOLVE: [&str; 8] = [
    "--source",
    "0.0015,0.0015,0.006",
    "--freqs",
    "40e3,80e3",
    "--ppw",
    "6",
    "--quiet",
    "--json",
];

fn beampattern(shape: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    pinna()
        .args(["beampattern", "--shape"])
        .arg(shape)
        .args(SOLVE)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

fn farfield(solution: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    pinna()
        .args(["farfield", "--quiet", "--json", "--solution"])
        .arg(solution)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

fn ok(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Fails with exit 1, an error containing each of `want`, and no `out`.
fn refused(o: &std::process::Output, out: &Path, want: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    for w in want {
        assert!(err.contains(w), "expected '{w}' in: {err}");
    }
    assert!(!out.exists(), "{} was written", out.display());
}

/// max |a − b| / max |b|
fn rel_diff(a: &[Complex64], b: &[Complex64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let m = b.iter().map(|v| v.norm()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max)
        / m
}

#[test]
fn farfield_re_evaluates_a_stored_solution_on_new_grids_without_solving() {
    let dir_tmp = tmpdir("grids");
    let dir = dir_tmp.path();
    let shape = dir.join("block.h5");
    block_shape(&shape);
    let sol = dir.join("sol.h5");
    let v = ok(&beampattern(
        &shape,
        &sol,
        &["--dir-step", "30", "--keep-farfield"],
    ));
    assert_eq!(v["keep_farfield"], true);
    assert_eq!(v["grid"]["kind"], "azel");
    assert_eq!(v["grid"]["directions"], 12 * 7);
    for s in v["solves"].as_array().unwrap() {
        assert!(s["farfield_points"].as_u64().unwrap() > 1000, "{s}");
    }
    let stored = acoustics::solution::read_solution(&sol, u64::MAX).unwrap();

    // 1. the same grid: bitwise the stored beampattern
    let same = dir.join("same.h5");
    let r = ok(&farfield(&sol, &same, &["--dir-step", "30"]));
    assert_eq!(r["grid"]["directions"], 84);
    let again = acoustics::sofa::read_hdf5(&same, u64::MAX).unwrap();
    assert_eq!(again, stored.beampattern);

    // 2. HEALPix nside 4 (192 directions) into SOFA: the plain sum of the stored far
    // field (not the fast path) on lobes' pixel centres, to rounding
    let hp = dir.join("hp4.sofa");
    let r = ok(&farfield(&sol, &hp, &["--healpix", "4"]));
    assert_eq!(r["grid"]["kind"], "healpix");
    assert_eq!(r["farfield_points"].as_array().unwrap().len(), 2);
    let got = acoustics::sofa::read_sofa(&hp, u64::MAX).unwrap();
    let grid = lobes::healpix::HealpixGrid::new(4).unwrap();
    let centres = lobes::grid::SphericalGrid::centres(&grid);
    assert_eq!(got.directions_rad.len(), centres.len());
    assert_eq!(got.frequencies_hz, vec![40e3, 80e3]);
    for (fi, ff) in stored.farfields.iter().enumerate() {
        let direct: Vec<Complex64> = centres
            .iter()
            .map(|d| ff.eval_direct(acoustics::farfield::direction(d.az, d.el)))
            .collect();
        let e = rel_diff(got.at_frequency(fi), &direct);
        eprintln!("HEALPix 4, frequency {fi}: farfield vs eval_direct {e:.2e}");
        assert!(e < 1e-11, "frequency {fi}: {e:.3e}");
    }
    // the SOFA keeps the excitation's SourceType from the solution file
    let f = hdf5::File::open(&hp).unwrap();
    let st: hdf5::types::FixedAscii<1024> = f.attr("SourceType").unwrap().read_scalar().unwrap();
    assert!(st.as_str().contains("point source"), "{}", st.as_str());
    drop(f);

    // 3. a fresh solve on that grid: the same values (the stored data is what the solve
    // computes and the direction list is the same; measured bitwise equal, 1e-9 allows
    // for a solver whose parallel reductions round differently from run to run)
    let fresh = dir.join("fresh.h5");
    let v = ok(&beampattern(&shape, &fresh, &["--healpix", "4"]));
    assert_eq!(v["grid"]["nside"], 4);
    let fresh = acoustics::sofa::read_hdf5(&fresh, u64::MAX).unwrap();
    let e = rel_diff(&got.values, &fresh.values);
    eprintln!("HEALPix 4: farfield vs a fresh beampattern solve {e:.2e}");
    assert!(e < 1e-9, "{e:.3e}");

    // 4. a measured grid from a SOFA file: the HEALPix SOFA just written
    // (FreeFieldDirectivityTF: ReceiverPosition, degrees)
    let measured = dir.join("measured.h5");
    let r = ok(&farfield(
        &sol,
        &measured,
        &["--grid-from", hp.to_str().unwrap()],
    ));
    assert_eq!(r["grid"]["variable"], "ReceiverPosition");
    let m = acoustics::sofa::read_hdf5(&measured, u64::MAX).unwrap();
    let e = rel_diff(&m.values, &got.values);
    assert!(e < 1e-11, "{e:.3e}");

    // 5. a receiver measurement written by sofar (SimpleFreeFieldHRIR: SourcePosition,
    // spherical and cartesian): the output's directions are its positions
    if require_python(&["sofar", "numpy"], "the sofar grid check") {
        let script = r#"
import sys, sofar, numpy as np
pos = np.array([[az, el, 1.2] for az in (-150.0, -30.0, 0.0, 45.0, 170.0) for el in (-60.0, 0.0, 30.0, 80.0)])
for path, cart in ((sys.argv[1], False), (sys.argv[2], True)):
    s = sofar.Sofa("SimpleFreeFieldHRIR")
    if cart:
        a, e = np.radians(pos[:, 0]), np.radians(pos[:, 1])
        s.SourcePosition = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], 1) * 2.0
        s.SourcePosition_Type, s.SourcePosition_Units = "cartesian", "metre"
    else:
        s.SourcePosition = pos
    s.Data_IR = np.zeros((len(pos), 2, 8))
    sofar.write_sofa(path, s)
"#;
        let (sph, cart) = (dir.join("hrir-sph.sofa"), dir.join("hrir-cart.sofa"));
        let o = std::process::Command::new("python3")
            .args(["-c", script])
            .arg(&sph)
            .arg(&cart)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut want = Vec::new();
        for az in [-150.0f64, -30.0, 0.0, 45.0, 170.0] {
            for el in [-60.0f64, 0.0, 30.0, 80.0] {
                want.push(acoustics::farfield::direction(
                    az.to_radians(),
                    el.to_radians(),
                ));
            }
        }
        for src in [&sph, &cart] {
            let out = dir.join("hrir-grid.h5");
            let r = ok(&farfield(
                &sol,
                &out,
                &["--grid-from", src.to_str().unwrap()],
            ));
            assert_eq!(r["grid"]["variable"], "SourcePosition");
            assert_eq!(r["grid"]["conventions"], "SimpleFreeFieldHRIR");
            let bp = acoustics::sofa::read_hdf5(&out, u64::MAX).unwrap();
            assert_eq!(bp.directions_rad.len(), want.len());
            for (d, w) in bp.directions_rad.iter().zip(&want) {
                let u = acoustics::farfield::direction(d[0], d[1]);
                let e = (0..3).map(|i| (u[i] - w[i]).abs()).fold(0.0, f64::max);
                assert!(e < 1e-12, "{}: {d:?} vs {w:?}", src.display());
            }
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_grids_and_solutions_are_refused_without_output() {
    let dir_tmp = tmpdir("bad");
    let dir = dir_tmp.path();
    let shape = dir.join("block.h5");
    block_shape(&shape);
    let out = dir.join("out.sofa");
    // --keep-farfield needs a plain-HDF5 --out: refused before the solve
    let o = beampattern(&shape, &out, &["--keep-farfield"]);
    refused(&o, &out, &["--keep-farfield", "out.sofa", "FILE.h5"]);
    // nside not a power of two, in both commands
    let o = beampattern(&shape, &out, &["--healpix", "3"]);
    refused(&o, &out, &["--healpix 3", "power of two"]);
    let plain = dir.join("plain.h5");
    let o = farfield(&plain, &out, &["--healpix", "12"]);
    refused(&o, &out, &["--healpix 12", "power of two"]);
    // a beampattern without far-field data
    ok(&beampattern(&shape, &plain, &["--dir-step", "45"]));
    let o = farfield(&plain, &out, &["--dir-step", "10"]);
    refused(
        &o,
        &out,
        &["--solution", "plain.h5", "/farfield", "--keep-farfield"],
    );
    // no grid, two grids
    let o = farfield(&plain, &out, &[]);
    refused(&o, &out, &["--dir-step", "--healpix", "--grid-from"]);
    let o = farfield(&plain, &out, &["--dir-step", "10", "--healpix", "4"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
    // a SOFA grid of an unknown position type: the attribute is named
    let odd = dir.join("odd.sofa");
    {
        use hdf5::types::FixedAscii;
        let f = hdf5::File::create(&odd).unwrap();
        let attr = |loc: &hdf5::Location, name: &str, v: &str| {
            let s = FixedAscii::<64>::from_ascii(v.as_bytes()).unwrap();
            loc.new_attr::<FixedAscii<64>>()
                .create(name)
                .unwrap()
                .write_scalar(&s)
                .unwrap();
        };
        attr(&f, "SOFAConventions", "SimpleFreeFieldHRIR");
        let ds = f
            .new_dataset::<f64>()
            .shape([2, 3])
            .create("SourcePosition")
            .unwrap();
        ds.write_raw(&[0.0, 0.0, 1.0, 90.0, 0.0, 1.0]).unwrap();
        attr(&ds, "Type", "spherical-harmonic");
        attr(&ds, "Units", "degree, degree, metre");
    }
    let o = beampattern(&shape, &out, &["--grid-from", odd.to_str().unwrap()]);
    refused(
        &o,
        &out,
        &[
            "--grid-from",
            "odd.sofa",
            "SourcePosition:Type",
            "spherical-harmonic",
        ],
    );
    let _ = std::fs::remove_dir_all(dir);
}
