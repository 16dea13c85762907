//! Solution files (`acoustics::solution`): the far field written, read back and
//! re-evaluated. On the stored directions the values come back bitwise (same data, same
//! direction list, deterministic `eval_many`); on a new grid they equal the plain sum
//! `eval_direct` of the far field *before* it was written (which neither the file nor
//! the fast path produced) to rounding, and for the exact free monopole the analytic
//! far field e^{−ik x̂·x₀}/(4π) to the quadrature's accuracy. Bad files are refused
//! naming the file and the field; SOFA position grids (`read_sofa_directions`) in
//! spherical and cartesian form give the same directions, other types are refused.
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use acoustics::beampattern::Beampattern;
use acoustics::farfield::{direction, Cutoff, FarField};
use acoustics::grid::{Face, Grid, GridSpec};
use acoustics::sofa::{read_sofa_directions, write_hdf5};
use acoustics::solution::{read_solution, write_solution};
use acoustics::voxelize::fill_sphere;
use num_complex::Complex64;

const C: f64 = 343.0;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
}

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn tmp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-solution-{name}-"))
        .tempdir()
        .unwrap()
}

/// A grid of `ppw` nodes per wavelength at `f` around a box of half-side `half`
/// wavelengths with a tissue sphere, the cutoff one cell outside the box.
fn scene(f: f64, ppw: f64, half: f64, baffle: bool) -> (Grid, Cutoff, f64, f64) {
    let lambda = C / f;
    let h = lambda / ppw;
    let l = half * lambda;
    let mut spec = GridSpec::new([-l; 3], [l; 3], h, 6.0 * h, f);
    if baffle {
        spec.faces[2][0] = Face::Rigid;
    }
    let mut grid = Grid::new(&spec).unwrap();
    fill_sphere(&mut grid, [0.1 * l, 0.0, 0.2 * l], 0.4 * l);
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], h).unwrap();
    (grid, cut, 2.0 * PI / lambda, l)
}

fn random_field(grid: &Grid, mut seed: u64) -> Vec<Complex64> {
    let m = grid.nodes();
    (0..m[0] * m[1] * m[2])
        .map(|_| Complex64::new(lcg(&mut seed), lcg(&mut seed)))
        .collect()
}

/// The `pinna beampattern --dir-step` grid, radians.
fn azel(step: f64) -> Vec<[f64; 2]> {
    let (ne, na) = ((180.0 / step) as usize, (360.0 / step) as usize);
    (0..=ne)
        .flat_map(|ie| {
            (0..na).map(move |ia| {
                [
                    (-180.0 + ia as f64 * step).to_radians(),
                    (-90.0 + ie as f64 * step).to_radians(),
                ]
            })
        })
        .collect()
}

/// Directions with no shared component, radians.
fn scattered(n: usize, mut seed: u64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| {
            let z = 2.0 * lcg(&mut seed);
            [2.0 * PI * lcg(&mut seed), z.asin()]
        })
        .collect()
}

fn units(d: &[[f64; 2]]) -> Vec<[f64; 3]> {
    d.iter().map(|d| direction(d[0], d[1])).collect()
}

/// max |a − b| / max |b|
fn rel_diff(a: &[Complex64], b: &[Complex64]) -> f64 {
    let m = b.iter().map(|v| v.norm()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max)
        / m
}

/// Two frequencies of random data (one with a baffle), stored on a 30° grid.
fn stored(dir: &Path) -> (PathBuf, Vec<FarField>, Beampattern) {
    let mut ffs = Vec::new();
    let dirs = azel(30.0);
    let mut values = Vec::new();
    for (f, baffle, seed) in [(40e3, false, 3), (60e3, true, 5)] {
        let (grid, cut, k, _) = scene(f, 5.0, 0.6, baffle);
        let ff = FarField::new(&grid, &random_field(&grid, seed), k, &cut).unwrap();
        values.extend(ff.eval_many(&units(&dirs)));
        ffs.push(ff);
    }
    let bp = Beampattern {
        frequencies_hz: vec![40e3, 60e3],
        directions_rad: dirs,
        values,
        source_m: [0.001, 0.0, -0.002],
    };
    let p = dir.join("solution.h5");
    write_solution(&p, &bp, &ffs, "test source").unwrap();
    (p, ffs, bp)
}

#[test]
fn stored_far_field_reproduces_the_beampattern_bitwise_and_the_direct_sum_on_new_grids() {
    let dir_tmp = tmp("rt");
    let dir = dir_tmp.path();
    let (p, ffs, bp) = stored(dir);
    let sol = read_solution(&p, u64::MAX).unwrap();
    assert_eq!(sol.beampattern, bp);
    assert_eq!(sol.source_type, "test source");
    assert_eq!(sol.farfields.len(), 2);
    assert!(sol.farfields[1].mirror.is_some() && sol.farfields[0].mirror.is_none());
    for (a, b) in sol.farfields.iter().zip(&ffs) {
        assert!(a.len() > 1000, "{} points", a.len());
        assert_eq!(a.to_parts(), b.to_parts());
        assert_eq!(a.points, b.points, "points rebuilt from the point tables");
    }
    // the stored grid again: the same values, bitwise
    let again = sol.evaluate(&bp.directions_rad);
    assert_eq!(again.values, bp.values);
    // new grids: the separable sum on the read-back data against the plain sum of the
    // far fields as computed before writing
    for (name, dirs) in [("az/el 7.5°", azel(7.5)), ("scattered", scattered(60, 9))] {
        let new = sol.evaluate(&dirs);
        assert_eq!(new.directions_rad, dirs);
        for (fi, ff) in ffs.iter().enumerate() {
            let direct: Vec<Complex64> = units(&dirs).iter().map(|&d| ff.eval_direct(d)).collect();
            let e = rel_diff(new.at_frequency(fi), &direct);
            eprintln!(
                "{name}, frequency {fi}: {} directions, vs eval_direct {e:.2e}",
                dirs.len()
            );
            assert!(e < 1e-11, "{name}, frequency {fi}: {e:.3e}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The nodal values of the free monopole e^{ik|y−x₀|}/(4π|y−x₀|) have the far field
/// e^{−ik x̂·x₀}/(4π): the stored far field, evaluated on a grid it was not stored on,
/// must give it to the trilinear quadrature's accuracy (a few per cent at 10 ppw).
#[test]
fn stored_monopole_far_field_matches_the_analytic_one_on_a_new_grid() {
    let f = 40e3;
    let lambda = C / f;
    let h = lambda / 10.0;
    let l = 0.5 * lambda;
    let spec = GridSpec::new([-l; 3], [l; 3], h, 6.0 * h, f);
    let grid = Grid::new(&spec).unwrap();
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], h).unwrap();
    let k = 2.0 * PI / lambda;
    let x0 = [0.2 * l, -0.1 * l, 0.15 * l];
    let m = grid.nodes();
    let mut u = vec![Complex64::new(0.0, 0.0); m[0] * m[1] * m[2]];
    for kk in 0..m[2] {
        for j in 0..m[1] {
            for i in 0..m[0] {
                let y = grid.node_position(i, j, kk);
                let r = ((y[0] - x0[0]).powi(2) + (y[1] - x0[1]).powi(2) + (y[2] - x0[2]).powi(2))
                    .sqrt()
                    .max(1e-3 * h);
                u[grid.node_index(i, j, kk)] = Complex64::from_polar(1.0, k * r) / (4.0 * PI * r);
            }
        }
    }
    let ff = FarField::new(&grid, &u, k, &cut).unwrap();
    let dirs = azel(45.0);
    let bp = Beampattern {
        frequencies_hz: vec![f],
        directions_rad: dirs.clone(),
        values: ff.eval_many(&units(&dirs)),
        source_m: x0,
    };
    let dir_tmp = tmp("mono");
    let dir = dir_tmp.path();
    let p = dir.join("mono.h5");
    write_solution(&p, &bp, &[ff], "monopole").unwrap();
    let sol = read_solution(&p, u64::MAX).unwrap();
    let new_dirs = azel(10.0);
    let got = sol.evaluate(&new_dirs);
    let exact: Vec<Complex64> = units(&new_dirs)
        .iter()
        .map(|d| {
            Complex64::from_polar(1.0, -k * (d[0] * x0[0] + d[1] * x0[1] + d[2] * x0[2]))
                / (4.0 * PI)
        })
        .collect();
    let e = rel_diff(&got.values, &exact);
    eprintln!("monopole at 10 ppw, 10° grid from a 45° solution: {e:.3e} relative");
    assert!(e < 0.05, "{e:.3e}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_solution_files_are_refused_naming_the_field() {
    let dir_tmp = tmp("bad");
    let dir = dir_tmp.path();
    let (p, _, bp) = stored(dir);
    // a beampattern without far-field data
    let plain = dir.join("plain.h5");
    write_hdf5(&plain, &bp).unwrap();
    let e = read_solution(&plain, u64::MAX).unwrap_err().to_string();
    assert!(
        e.contains("plain.h5") && e.contains("/farfield") && e.contains("--keep-farfield"),
        "{e}"
    );
    // a budget below the far fields' memory: refused before reading them
    let e = read_solution(&p, 200_000).unwrap_err().to_string();
    assert!(e.contains("memory budget"), "{e}");
    // a lattice index outside its table
    let broken = dir.join("broken.h5");
    std::fs::copy(&p, &broken).unwrap();
    {
        let f = hdf5::File::open_rw(&broken).unwrap();
        let ds = f.dataset("farfield/1/lattice").unwrap();
        let mut v = ds.read_raw::<u32>().unwrap();
        v[4] = 1_000_000;
        ds.write_raw(&v).unwrap();
    }
    let e = read_solution(&broken, u64::MAX).unwrap_err().to_string();
    assert!(
        e.contains("broken.h5") && e.contains("/farfield/1") && e.contains("lattice"),
        "{e}"
    );
    // a per-point array of the wrong length
    let short = dir.join("short.h5");
    std::fs::copy(&p, &short).unwrap();
    {
        let f = hdf5::File::open_rw(&short).unwrap();
        let g = f.group("farfield/0").unwrap();
        g.unlink("u").unwrap();
        g.new_dataset::<f64>()
            .shape([3, 2])
            .create("u")
            .unwrap()
            .write_raw(&[0.0; 6])
            .unwrap();
    }
    let e = read_solution(&short, u64::MAX).unwrap_err().to_string();
    assert!(
        e.contains("/farfield/0/u") && e.contains("expected ["),
        "{e}"
    );
    // one frequency's far field missing
    let missing = dir.join("missing.h5");
    std::fs::copy(&p, &missing).unwrap();
    {
        let f = hdf5::File::open_rw(&missing).unwrap();
        f.group("farfield").unwrap().unlink("1").unwrap();
    }
    let e = read_solution(&missing, u64::MAX).unwrap_err().to_string();
    assert!(
        e.contains("/farfield/1/lattice") && e.contains("missing"),
        "{e}"
    );
    // a far field stored for another frequency
    let wrong = dir.join("wrong.h5");
    std::fs::copy(&p, &wrong).unwrap();
    {
        let f = hdf5::File::open_rw(&wrong).unwrap();
        f.dataset("farfield/0/frequency_hz")
            .unwrap()
            .write_raw(&[41e3])
            .unwrap();
    }
    let e = read_solution(&wrong, u64::MAX).unwrap_err().to_string();
    assert!(e.contains("/farfield/0/frequency_hz"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

/// A minimal SOFA-like file: `SourcePosition` with the given Type/Units attributes
/// (fixed-length strings, as netCDF writes them) and a SOFAConventions attribute.
fn sofa_positions(path: &Path, conventions: &str, rows: &[[f64; 3]], ty: &str, units: &str) {
    use hdf5::types::FixedAscii;
    let f = hdf5::File::create(path).unwrap();
    let attr = |loc: &hdf5::Location, name: &str, v: &str| {
        let s = FixedAscii::<64>::from_ascii(v.as_bytes()).unwrap();
        loc.new_attr::<FixedAscii<64>>()
            .create(name)
            .unwrap()
            .write_scalar(&s)
            .unwrap();
    };
    attr(&f, "SOFAConventions", conventions);
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    let name = if conventions == "FreeFieldDirectivityTF" {
        "ReceiverPosition"
    } else {
        "SourcePosition"
    };
    let ds = f
        .new_dataset::<f64>()
        .shape([rows.len(), 3])
        .create(name)
        .unwrap();
    ds.write_raw(&flat).unwrap();
    attr(&ds, "Type", ty);
    attr(&ds, "Units", units);
}

#[test]
fn sofa_position_grids_spherical_and_cartesian_agree_and_others_are_refused() {
    let dir_tmp = tmp("sofa");
    let dir = dir_tmp.path();
    let sph: Vec<[f64; 3]> = (0..24)
        .map(|i| [-180.0 + 15.0 * i as f64, -80.0 + 7.0 * i as f64, 1.2])
        .collect();
    // the same positions as cartesian vectors of another radius
    let cart: Vec<[f64; 3]> = sph
        .iter()
        .map(|s| {
            let d = direction(s[0].to_radians(), s[1].to_radians());
            [2.5 * d[0], 2.5 * d[1], 2.5 * d[2]]
        })
        .collect();
    let a = dir.join("sph.sofa");
    sofa_positions(
        &a,
        "SimpleFreeFieldHRIR",
        &sph,
        "spherical",
        "degree, degree, metre",
    );
    let b = dir.join("cart.sofa");
    sofa_positions(&b, "SimpleFreeFieldHRIR", &cart, "cartesian", "meter");
    let ga = read_sofa_directions(&a, u64::MAX).unwrap();
    let gb = read_sofa_directions(&b, u64::MAX).unwrap();
    assert_eq!(ga.variable, "SourcePosition");
    assert_eq!(ga.conventions, "SimpleFreeFieldHRIR");
    assert_eq!(ga.directions_rad.len(), 24);
    for ((da, db), s) in ga.directions_rad.iter().zip(&gb.directions_rad).zip(&sph) {
        assert_eq!(*da, [s[0].to_radians(), s[1].to_radians()]);
        // −180° and +180° are one azimuth: compare the unit vectors
        let (u, v) = (direction(da[0], da[1]), direction(db[0], db[1]));
        let d = (0..3).map(|i| (u[i] - v[i]).abs()).fold(0.0, f64::max);
        assert!(d < 1e-14, "{da:?} vs {db:?}");
    }
    // a directivity file: ReceiverPosition
    let c = dir.join("dir.sofa");
    sofa_positions(
        &c,
        "FreeFieldDirectivityTF",
        &sph[..3],
        "spherical",
        "degree, degree, metre",
    );
    assert_eq!(
        read_sofa_directions(&c, u64::MAX).unwrap().variable,
        "ReceiverPosition"
    );
    // an unknown Type, wrong Units, an elevation beyond the pole, a zero vector
    for (name, rows, ty, un, want) in [
        (
            "t.sofa",
            &sph,
            "geodesic",
            "degree, degree, metre",
            "SourcePosition:Type",
        ),
        (
            "u.sofa",
            &sph,
            "spherical",
            "radian, radian, metre",
            "SourcePosition:Units",
        ),
        (
            "v.sofa",
            &cart,
            "cartesian",
            "millimetre",
            "SourcePosition:Units",
        ),
        (
            "e.sofa",
            &vec![[0.0, 95.0, 1.0]],
            "spherical",
            "degree, degree, metre",
            "row 0",
        ),
        (
            "z.sofa",
            &vec![[0.0, 0.0, 0.0]],
            "cartesian",
            "metre",
            "row 0",
        ),
    ] {
        let p = dir.join(name);
        sofa_positions(&p, "SimpleFreeFieldHRIR", rows, ty, un);
        let e = read_sofa_directions(&p, u64::MAX).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(want), "{e}");
    }
    // no SourcePosition at all
    let p = dir.join("none.sofa");
    hdf5::File::create(&p).unwrap();
    let e = read_sofa_directions(&p, u64::MAX).unwrap_err().to_string();
    assert!(e.contains("SourcePosition: missing"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}
