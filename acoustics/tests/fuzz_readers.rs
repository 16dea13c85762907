//! Property tests of the HDF5 readers of `acoustics` (issue 17): SOFA beampatterns and
//! direction grids, plain-HDF5 beampatterns and stored solutions (`pinna farfield`).
//! Valid files written by the crate's own writers are rewritten at the structure level —
//! datasets removed, reshaped to up to 2³⁰ per axis (chunked, never written), refilled
//! with hostile values; attributes removed or replaced by hostile text and numbers — and
//! read with a 64 MB budget: a value or an error naming the file, never a panic, and
//! never more than twice the budget held at once. `PINNA_FUZZ_CASES` sets the cases.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use acoustics::beampattern::Beampattern;
use acoustics::farfield::{Cutoff, FarField};
use acoustics::grid::{Grid, GridSpec};
use acoustics::sofa::{read_hdf5, read_sofa, read_sofa_directions, write_hdf5, write_sofa};
use acoustics::solution::{read_solution, write_solution};
use acoustics::voxelize::fill_sphere;
use num_complex::Complex64;
use proptest::prelude::*;

#[path = "../../tests/support/fuzz.rs"]
mod fuzz;
use fuzz::{config, scratch, within};

#[global_allocator]
static METER: fuzz::Meter = fuzz::Meter;

const BUDGET: u64 = 64_000_000;
const LIMIT: usize = 2 * BUDGET as usize;

/// The three seed files' bytes (SOFA, plain HDF5, solution), made once.
fn seeds() -> &'static [Vec<u8>; 3] {
    static SEEDS: std::sync::OnceLock<[Vec<u8>; 3]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        let d = scratch("seeds");
        let (a, b, c) = write_seeds(d.path());
        [a, b, c].map(|p| std::fs::read(p).unwrap())
    })
}

/// Seed `k` of [`seeds`] written into a fresh scratch folder.
fn seed_file(k: usize, name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = scratch(name);
    let p = d.path().join(name);
    std::fs::write(&p, &seeds()[k]).unwrap();
    (d, p)
}

/// Two frequencies on a 60° grid, values from a small sphere's far field.
fn write_seeds(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let f = 40e3;
    let lambda = 343.0 / f;
    let (h, l) = (lambda / 4.0, 0.6 * lambda);
    let spec = GridSpec::new([-l; 3], [l; 3], h, 6.0 * h, f);
    let mut grid = Grid::new(&spec).unwrap();
    fill_sphere(&mut grid, [0.0; 3], 0.4 * l);
    let cut = Cutoff::for_grid(&grid, [-l; 3], [l; 3], h).unwrap();
    let m = grid.nodes();
    let u: Vec<Complex64> = (0..m[0] * m[1] * m[2])
        .map(|i| Complex64::new((i % 7) as f64, (i % 5) as f64 - 2.0))
        .collect();
    let ff = FarField::new(&grid, &u, 2.0 * PI / lambda, &cut).unwrap();
    let dirs: Vec<[f64; 2]> = (0..6)
        .flat_map(|a| {
            (0..3).map(move |e| {
                [
                    (a as f64 * 60.0 - 180.0).to_radians(),
                    (e as f64 * 60.0 - 60.0).to_radians(),
                ]
            })
        })
        .collect();
    let units: Vec<[f64; 3]> = dirs
        .iter()
        .map(|d| acoustics::farfield::direction(d[0], d[1]))
        .collect();
    let mut values = ff.eval_many(&units);
    values.extend(values.clone());
    let bp = Beampattern {
        frequencies_hz: vec![f, f * 1.5],
        directions_rad: dirs,
        values,
        source_m: [0.001, 0.0, -0.002],
    };
    let (sofa, plain, sol) = (
        dir.join("bp.sofa"),
        dir.join("bp.h5"),
        dir.join("solution.h5"),
    );
    write_sofa(&sofa, &bp, &Default::default()).unwrap();
    write_hdf5(&plain, &bp).unwrap();
    write_solution(&sol, &bp, &[ff.clone(), ff], "test source").unwrap();
    (sofa, plain, sol)
}

/// A read beampattern is consistent with itself.
fn consistent(bp: &Beampattern) -> Result<(), TestCaseError> {
    prop_assert_eq!(
        bp.values.len(),
        bp.frequencies_hz.len() * bp.directions_rad.len()
    );
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn sofa_rewrites_give_a_value_or_an_error(h5 in fuzz::h5_edits()) {
        let (_d, p) = seed_file(0, "bp.sofa");
        if fuzz::rewrite_h5(&p, &h5).is_ok() {
            if let Ok(bp) = within(LIMIT, "sofa", || read_sofa(&p, BUDGET))? {
                consistent(&bp)?;
            }
            if let Ok(g) = within(LIMIT, "sofa grid", || read_sofa_directions(&p, BUDGET))? {
                prop_assert!(!g.directions_rad.is_empty());
                prop_assert!(g.directions_rad.iter().flatten().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn plain_hdf5_rewrites_give_a_value_or_an_error(h5 in fuzz::h5_edits()) {
        let (_d, p) = seed_file(1, "bp.h5");
        if fuzz::rewrite_h5(&p, &h5).is_ok() {
            if let Ok(bp) = within(LIMIT, "hdf5", || read_hdf5(&p, BUDGET))? {
                consistent(&bp)?;
            }
        }
    }

    #[test]
    fn solution_rewrites_give_a_value_or_an_error(h5 in fuzz::h5_edits()) {
        let (_d, p) = seed_file(2, "solution.h5");
        if fuzz::rewrite_h5(&p, &h5).is_ok() {
            if let Ok(s) = within(LIMIT, "solution", || read_solution(&p, BUDGET))? {
                consistent(&s.beampattern)?;
                prop_assert_eq!(s.farfields.len(), s.beampattern.frequencies_hz.len());
                // Re-evaluation on a new direction must not panic either.
                let _ = within(LIMIT, "evaluate", || s.evaluate(&[[0.3, 0.2]]))?;
            }
        }
    }
}
