//! The canonical validation cases of issue 5, set up on the FEM (their analytic series
//! live in `validation::analytic`):
//!
//! * `Piston`: a circular piston of radius a, uniform normal velocity, in an infinite
//!   rigid baffle z = 0 (the grid's low z face is rigid); polar angle from +z.
//! * `SphereMonopole`: unit monopole on the +z axis at r₀ from the centre of a rigid
//!   sphere of radius a (staircase, cell-centre rule).
//! * `SphereCap`: the polar cap θ < α (around +z) of a rigid sphere vibrates with uniform
//!   radial velocity.
//!
//! Directions are in the x–z plane (azimuth 0), x̂ = (sin θ, 0, cos θ). The physical scale
//! is arbitrary (gains are normalised); f = 40 kHz and c = 343 m/s are used, a = ka/k.

use std::f64::consts::PI;
use std::time::Instant;

use num_complex::Complex64;

use crate::error::{AcousticsError, Result};
use crate::farfield::{Cutoff, FarField};
use crate::grid::{Face, Grid, GridSpec, PmlParams};
use crate::helmholtz::{solve, SolveInfo, SolverParams};
use crate::source::Source;
use crate::voxelize::fill_sphere;

/// Nodes per wavelength used when none is given: the coarsest that met the 0.5 dB bar on
/// all four validation cases (BENCHMARKS.md, acoustics convergence table).
pub const DEFAULT_PPW: f64 = 15.0;

/// A validation case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Case {
    /// Baffled circular piston.
    Piston,
    /// Monopole at r₀ = `r0_over_a`·a on +z outside a rigid sphere.
    SphereMonopole {
        /// r₀/a (> 1).
        r0_over_a: f64,
    },
    /// Vibrating polar cap of half-angle α on a rigid sphere.
    SphereCap {
        /// α, radians.
        half_angle_rad: f64,
    },
}

/// Grid and solver settings of a case run.
#[derive(Clone, Debug)]
pub struct CaseSettings {
    /// Nodes per wavelength.
    pub ppw: f64,
    /// Air margin between object box and PML, wavelengths (at least 6 cells are kept).
    pub margin_wavelengths: f64,
    /// Also resolve the source standoff: for `SphereMonopole`, h ≤ r₀ − a (the staircase
    /// must not swallow the gap between sphere and source). Part of the default
    /// resolution; off for pure nodes-per-wavelength studies.
    pub resolve_standoff: bool,
    /// PML profile and thickness.
    pub pml: PmlParams,
    /// Solver parameters.
    pub solver: SolverParams,
}

impl Default for CaseSettings {
    fn default() -> Self {
        Self {
            ppw: DEFAULT_PPW,
            margin_wavelengths: 0.3,
            resolve_standoff: true,
            pml: PmlParams::default(),
            solver: SolverParams::default(),
        }
    }
}

/// What a case run returns.
#[derive(Clone, Debug)]
pub struct CaseResult {
    /// Polar angles, radians.
    pub polar_rad: Vec<f64>,
    /// Complex far field per angle.
    pub far_field: Vec<Complex64>,
    /// Solver report.
    pub info: SolveInfo,
    /// Grid cells per axis.
    pub cells: [usize; 3],
    /// Wall-clock seconds (grid, solve, far field).
    pub seconds: f64,
}

/// A case's grid, object box (min, max), wavenumber k and radius a.
pub type CaseGrid = (Grid, [f64; 3], [f64; 3], f64, f64);

/// Builds the grid of a case (without solving).
pub fn case_grid(case: Case, ka: f64, settings: &CaseSettings) -> Result<CaseGrid> {
    if !(ka > 0.0 && ka.is_finite() && settings.ppw >= 3.0) {
        return Err(AcousticsError::InvalidParameter {
            name: "ka/ppw",
            value: format!("{ka}/{}", settings.ppw),
            expected: "ka > 0 and ppw ≥ 3",
        });
    }
    let f = 40e3;
    let c = crate::grid::SPEED_OF_SOUND;
    let k = 2.0 * PI * f / c;
    let lambda = c / f;
    let a = ka / k;
    let mut h = lambda / settings.ppw;
    if let (Case::SphereMonopole { r0_over_a }, true) = (case, settings.resolve_standoff) {
        if r0_over_a > 1.0 {
            h = h.min((r0_over_a - 1.0) * a);
        }
    }
    let margin = (settings.margin_wavelengths * lambda).max(6.0 * h);
    let (omin, omax, faces) = match case {
        Case::Piston => {
            let mut faces = [[Face::Pml; 2]; 3];
            faces[2][0] = Face::Rigid;
            ([-a, -a, 0.0], [a, a, 0.0], faces)
        }
        Case::SphereMonopole { r0_over_a } => {
            if !(r0_over_a > 1.0) {
                return Err(AcousticsError::InvalidParameter {
                    name: "r0_over_a",
                    value: format!("{r0_over_a}"),
                    expected: "r0/a > 1 (the source must be in air)",
                });
            }
            (
                [-a, -a, -a],
                [a, a, a * r0_over_a.max(1.0)],
                [[Face::Pml; 2]; 3],
            )
        }
        Case::SphereCap { half_angle_rad } => {
            if !(half_angle_rad > 0.0 && half_angle_rad <= PI) {
                return Err(AcousticsError::InvalidParameter {
                    name: "cap_half_angle",
                    value: format!("{half_angle_rad}"),
                    expected: "0 < α ≤ π",
                });
            }
            ([-a; 3], [a; 3], [[Face::Pml; 2]; 3])
        }
    };
    let mut spec = GridSpec::new(omin, omax, h, margin, f);
    spec.faces = faces;
    spec.pml = settings.pml;
    let mut grid = Grid::new_checked(&spec, settings.solver.memory_limit_bytes)?;
    if !matches!(case, Case::Piston) {
        fill_sphere(&mut grid, [0.0; 3], a);
    }
    if let Case::SphereMonopole { r0_over_a } = case {
        // At coarse h the staircase surface lies up to h/2 outside the sphere, so a source
        // close to it can fall in a tissue cell: that one cell is returned to the air (a
        // dimple of at most one cell, vanishing as h → 0).
        if let Some(c) = grid.cell_of([0.0, 0.0, r0_over_a * a]) {
            let ci = grid.cell_index(c[0], c[1], c[2]);
            grid.tissue[ci] = false;
        }
    }
    Ok((grid, omin, omax, k, a))
}

/// Runs a case: grid, solve, far field at the given polar angles (azimuth 0).
pub fn run_case(
    case: Case,
    ka: f64,
    polar_rad: &[f64],
    settings: &CaseSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<CaseResult> {
    let t0 = Instant::now();
    let (grid, omin, omax, k, a) = case_grid(case, ka, settings)?;
    let piston = move |y: [f64; 3]| -> Option<[f64; 3]> {
        (y[0] * y[0] + y[1] * y[1] < a * a && y[2].abs() < 1e-9 * a).then_some([0.0, 0.0, 1.0])
    };
    let cap_alpha = match case {
        Case::SphereCap { half_angle_rad } => half_angle_rad,
        _ => 0.0,
    };
    let h = grid.h;
    let cap = move |y: [f64; 3]| -> Option<[f64; 3]> {
        let r = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
        if r == 0.0 || r > a + 2.0 * h {
            return None;
        }
        let th = (y[2] / r).clamp(-1.0, 1.0).acos();
        (th < cap_alpha).then_some([y[0] / r, y[1] / r, y[2] / r])
    };
    let source = match case {
        Case::Piston => Source::Patch(&piston),
        Case::SphereMonopole { r0_over_a } => Source::Monopole([0.0, 0.0, r0_over_a * a]),
        Case::SphereCap { .. } => Source::Patch(&cap),
    };
    let sol = solve(&grid, k, &source, &settings.solver, progress)?;
    let cut = Cutoff::for_grid(&grid, omin, omax, grid.h)?;
    let ff = FarField::new(&grid, &sol.u, k, &cut)?;
    let far_field = polar_rad
        .iter()
        .map(|&t| ff.eval([t.sin(), 0.0, t.cos()]))
        .collect();
    Ok(CaseResult {
        polar_rad: polar_rad.to_vec(),
        far_field,
        info: sol.info,
        cells: grid.n,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Gains in dB normalised to 0 dB at the maximum.
pub fn gain_db(values: &[f64]) -> Vec<f64> {
    let m = values.iter().cloned().fold(0.0, f64::max);
    values.iter().map(|v| 20.0 * (v / m).log10()).collect()
}

/// RMS dB difference over the angles where the reference gain exceeds `floor_db`.
pub fn rms_db_error(reference_db: &[f64], test_db: &[f64], floor_db: f64) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (r, t) in reference_db.iter().zip(test_db) {
        if *r > floor_db {
            s += (r - t).powi(2);
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}

/// Direction of the maximum of a sampled gain curve, refined by a parabola through the
/// maximum sample and its neighbours (same units as `angles`).
pub fn mainlobe_direction(angles: &[f64], gain_db: &[f64]) -> f64 {
    let (i, _) =
        gain_db.iter().enumerate().fold(
            (0, f64::NEG_INFINITY),
            |b, (i, &g)| if g > b.1 { (i, g) } else { b },
        );
    if i == 0 || i + 1 >= angles.len() {
        return angles[i];
    }
    let (y0, y1, y2) = (gain_db[i - 1], gain_db[i], gain_db[i + 1]);
    let den = y0 - 2.0 * y1 + y2;
    if den.abs() < 1e-300 {
        return angles[i];
    }
    let d = 0.5 * (y0 - y2) / den;
    angles[i] + d * (angles[i + 1] - angles[i - 1]) / 2.0
}
