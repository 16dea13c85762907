//! Spherical grids: directions, exact cell solid angles and cell adjacency.
//!
//! Directions follow SOFA (DESIGN.md, "Spherical maps"): azimuth φ counter-clockwise from
//! +x in the horizontal plane, elevation ϑ from that plane towards +z, so the unit vector
//! is x̂ = (cos ϑ cos φ, cos ϑ sin φ, sin ϑ). Radians inside the crate.
//!
//! Integrals over the sphere are sums over cells, ∫ f dΩ ≈ Σᵢ f(x̂ᵢ) ΔΩᵢ, with ΔΩᵢ the exact
//! solid angle of cell i. Thesis eq. 6.1 writes the weight as sin(elevation); with
//! elevation measured from the horizontal the correct weight is dΩ = cos ϑ dϑ dφ, whose
//! exact integral over an azimuth/elevation cell is
//!
//! ```text
//!     ΔΩ = Δφ · (sin ϑ_top − sin ϑ_bottom).
//! ```
//!
//! Two grids implement [`SphericalGrid`]: [`AzElGrid`] (regular cells in azimuth and
//! elevation; neighbours wrap at azimuth ±180° and all cells of the first and of the last
//! row touch their pole, so they are mutually adjacent) and
//! [`HealpixGrid`](crate::healpix::HealpixGrid) (equal area, 4π/(12 nside²) per pixel).
//! Adjacency is 8-connectivity: cells sharing an edge or a corner.

use crate::error::{LobesError, Result};
use crate::healpix::HealpixGrid;
use std::f64::consts::{FRAC_PI_2, PI};

/// A direction on the unit sphere (SOFA convention, radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Direction {
    /// Azimuth, counter-clockwise from +x, radians.
    pub az: f64,
    /// Elevation from the horizontal plane, radians, in [−π/2, π/2].
    pub el: f64,
}

impl Direction {
    /// From azimuth and elevation in radians.
    pub fn new(az: f64, el: f64) -> Self {
        Self { az, el }
    }

    /// From azimuth and elevation in degrees.
    pub fn from_degrees(az_deg: f64, el_deg: f64) -> Self {
        Self::new(az_deg.to_radians(), el_deg.to_radians())
    }

    /// Unit vector (cos ϑ cos φ, cos ϑ sin φ, sin ϑ).
    pub fn to_unit(self) -> [f64; 3] {
        let (se, ce) = self.el.sin_cos();
        let (sa, ca) = self.az.sin_cos();
        [ce * ca, ce * sa, se]
    }

    /// From any non-zero vector (normalised here). Azimuth in (−π, π].
    pub fn from_vector(v: [f64; 3]) -> Self {
        let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let z = (v[2] / r).clamp(-1.0, 1.0);
        Self {
            az: v[1].atan2(v[0]),
            el: z.asin(),
        }
    }

    /// Great-circle angle to another direction, radians (stable for small angles).
    pub fn angle_to(self, other: Direction) -> f64 {
        angle_between(self.to_unit(), other.to_unit())
    }
}

/// Angle between two unit vectors, atan2(|a×b|, a·b).
pub fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let s = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    s.atan2(d)
}

/// A partition of the sphere into cells, each with a centre direction, an exact solid
/// angle and a list of neighbouring cells.
pub trait SphericalGrid: Send + Sync {
    /// Number of cells.
    fn len(&self) -> usize;
    /// True when the grid has no cells (never, for a valid grid).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Centre direction of cell `i`.
    fn centre(&self, i: usize) -> Direction;
    /// Exact solid angle of cell `i`, steradians.
    fn solid_angle(&self, i: usize) -> f64;
    /// Clears `out` and fills it with the cells adjacent to `i` (edge or corner).
    fn neighbours(&self, i: usize, out: &mut Vec<usize>);
    /// The cell that contains direction `d`.
    fn locate(&self, d: Direction) -> usize;
    /// Value at `d` of a field given by its cell values (second-order accurate for smooth
    /// fields; see each grid for the scheme).
    fn interpolate(&self, values: &[f64], d: Direction) -> f64;
    /// A short human-readable description, e.g. `azel 360x180`.
    fn describe(&self) -> String;
    /// Clears `out` and fills it with k × k sample points of cell `i` and their solid
    /// angles, which partition the cell (they sum to its solid angle).
    fn subcell_points(&self, i: usize, k: usize, out: &mut Vec<(Direction, f64)>);

    /// All solid angles.
    fn solid_angles(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.solid_angle(i)).collect()
    }
    /// All centres.
    fn centres(&self) -> Vec<Direction> {
        (0..self.len()).map(|i| self.centre(i)).collect()
    }
}

/// Regular azimuth/elevation cells covering the whole sphere.
///
/// Cell `(row, col)` has index `row * n_az + col`; row 0 is the southernmost
/// (elevation from −90° to −90° + Δϑ), column 0 starts at azimuth `az_start`
/// (default −180°). Cell centres are at `az_start + (col + ½)Δφ`, `−90° + (row + ½)Δϑ`.
#[derive(Clone, Debug, PartialEq)]
pub struct AzElGrid {
    n_az: usize,
    n_el: usize,
    az_start: f64,
    d_az: f64,
    d_el: f64,
    /// sin of the row edges, `n_el + 1` values.
    sin_edges: Vec<f64>,
}

impl AzElGrid {
    /// `n_az` cells in azimuth (≥ 3), `n_el` in elevation (≥ 2), azimuth starting at −π.
    pub fn new(n_az: usize, n_el: usize) -> Result<Self> {
        Self::with_start(n_az, n_el, -PI)
    }

    /// As [`AzElGrid::new`] with the first column's lower edge at `az_start` (radians).
    pub fn with_start(n_az: usize, n_el: usize, az_start: f64) -> Result<Self> {
        if n_az < 3 || n_el < 2 {
            return Err(LobesError::InvalidGrid(format!(
                "azimuth/elevation grid {n_az}x{n_el}: expected at least 3 azimuth and 2 elevation cells"
            )));
        }
        if !az_start.is_finite() {
            return Err(LobesError::InvalidGrid(format!(
                "azimuth start {az_start}: expected a finite angle"
            )));
        }
        let d_el = PI / n_el as f64;
        let sin_edges = (0..=n_el)
            .map(|k| {
                if k == 0 {
                    -1.0
                } else if k == n_el {
                    1.0
                } else {
                    (-FRAC_PI_2 + k as f64 * d_el).sin()
                }
            })
            .collect();
        Ok(Self {
            n_az,
            n_el,
            az_start,
            d_az: 2.0 * PI / n_az as f64,
            d_el,
            sin_edges,
        })
    }

    /// A grid of `step_deg` × `step_deg` cells (360/step and 180/step must be integers).
    pub fn with_step_degrees(step_deg: f64) -> Result<Self> {
        let n_az = 360.0 / step_deg;
        let n_el = 180.0 / step_deg;
        if step_deg.is_nan()
            || step_deg <= 0.0
            || (n_az - n_az.round()).abs() > 1e-9
            || (n_el - n_el.round()).abs() > 1e-9
        {
            return Err(LobesError::InvalidGrid(format!(
                "step {step_deg}°: expected a step that divides 180°"
            )));
        }
        Self::new(n_az.round() as usize, n_el.round() as usize)
    }

    /// Cells in azimuth.
    pub fn n_az(&self) -> usize {
        self.n_az
    }
    /// Cells in elevation.
    pub fn n_el(&self) -> usize {
        self.n_el
    }
    /// Lower azimuth edge of column 0, radians.
    pub fn az_start(&self) -> f64 {
        self.az_start
    }
    /// Index of cell (row, col).
    pub fn index(&self, row: usize, col: usize) -> usize {
        row * self.n_az + col
    }
    /// (row, col) of cell `i`.
    pub fn row_col(&self, i: usize) -> (usize, usize) {
        (i / self.n_az, i % self.n_az)
    }

    /// Continuous column coordinate of an azimuth (cell centres at integers), in [0, n_az).
    fn col_coord(&self, az: f64) -> f64 {
        let u = ((az - self.az_start) / self.d_az - 0.5).rem_euclid(self.n_az as f64);
        if u >= self.n_az as f64 {
            0.0
        } else {
            u
        }
    }

    /// Mean value over a pole row (the value assigned to the pole when interpolating).
    fn pole_value(&self, values: &[f64], row: usize) -> f64 {
        let s: f64 = values[row * self.n_az..(row + 1) * self.n_az].iter().sum();
        s / self.n_az as f64
    }

    fn row_value(&self, values: &[f64], row: usize, u: f64) -> f64 {
        let c0 = u.floor() as usize % self.n_az;
        let c1 = (c0 + 1) % self.n_az;
        let t = u - u.floor();
        let base = row * self.n_az;
        (1.0 - t) * values[base + c0] + t * values[base + c1]
    }
}

impl SphericalGrid for AzElGrid {
    fn len(&self) -> usize {
        self.n_az * self.n_el
    }

    fn centre(&self, i: usize) -> Direction {
        let (row, col) = self.row_col(i);
        let mut az = self.az_start + (col as f64 + 0.5) * self.d_az;
        if az > PI {
            az -= 2.0 * PI;
        }
        Direction::new(az, -FRAC_PI_2 + (row as f64 + 0.5) * self.d_el)
    }

    fn solid_angle(&self, i: usize) -> f64 {
        let row = i / self.n_az;
        self.d_az * (self.sin_edges[row + 1] - self.sin_edges[row])
    }

    fn neighbours(&self, i: usize, out: &mut Vec<usize>) {
        out.clear();
        let (row, col) = self.row_col(i);
        let n = self.n_az;
        let left = (col + n - 1) % n;
        let right = (col + 1) % n;
        for r in [row.wrapping_sub(1), row, row + 1] {
            if r >= self.n_el {
                continue;
            }
            if (r == 0 || r == self.n_el - 1) && r == row {
                // A pole row: every cell of it touches the pole.
                out.extend((0..n).map(|c| r * n + c).filter(|&j| j != i));
                continue;
            }
            for c in [left, col, right] {
                let j = r * n + c;
                if j != i {
                    out.push(j);
                }
            }
        }
    }

    fn locate(&self, d: Direction) -> usize {
        let col = ((d.az - self.az_start) / self.d_az)
            .floor()
            .rem_euclid(self.n_az as f64) as usize
            % self.n_az;
        let row = ((d.el + FRAC_PI_2) / self.d_el).floor();
        let row = row.clamp(0.0, (self.n_el - 1) as f64) as usize;
        self.index(row, col)
    }

    /// Bilinear in (azimuth, elevation) between cell centres, periodic in azimuth; above
    /// the last row of centres it interpolates linearly in elevation towards the pole,
    /// whose value is the mean of its row.
    fn interpolate(&self, values: &[f64], d: Direction) -> f64 {
        let u = self.col_coord(d.az);
        let v = (d.el + FRAC_PI_2) / self.d_el - 0.5; // row coordinate
        let last = (self.n_el - 1) as f64;
        if v <= 0.0 {
            let t = (v + 0.5) / 0.5; // 0 at the south pole, 1 at row 0's centres
            let p = self.pole_value(values, 0);
            return (1.0 - t.clamp(0.0, 1.0)) * p
                + t.clamp(0.0, 1.0) * self.row_value(values, 0, u);
        }
        if v >= last {
            let t = (v - last) / 0.5; // 0 at the last centres, 1 at the north pole
            let p = self.pole_value(values, self.n_el - 1);
            let t = t.clamp(0.0, 1.0);
            return (1.0 - t) * self.row_value(values, self.n_el - 1, u) + t * p;
        }
        let r0 = v.floor() as usize;
        let t = v - r0 as f64;
        (1.0 - t) * self.row_value(values, r0, u) + t * self.row_value(values, r0 + 1, u)
    }

    fn describe(&self) -> String {
        format!("azel {}x{}", self.n_az, self.n_el)
    }

    /// k × k sub-cells, equal in azimuth and elevation, with exact solid angles.
    fn subcell_points(&self, i: usize, k: usize, out: &mut Vec<(Direction, f64)>) {
        out.clear();
        let (row, col) = self.row_col(i);
        let el0 = -FRAC_PI_2 + row as f64 * self.d_el;
        let az0 = self.az_start + col as f64 * self.d_az;
        let (da, de) = (self.d_az / k as f64, self.d_el / k as f64);
        for a in 0..k {
            let e_lo = el0 + a as f64 * de;
            let w = da * ((e_lo + de).sin() - e_lo.sin());
            for b in 0..k {
                out.push((
                    Direction::new(az0 + (b as f64 + 0.5) * da, e_lo + 0.5 * de),
                    w,
                ));
            }
        }
    }
}

/// One of the supported grids, for code that picks the grid at run time.
#[derive(Clone, Debug)]
pub enum Grid {
    /// Azimuth/elevation cells.
    AzEl(AzElGrid),
    /// HEALPix, NESTED order.
    Healpix(HealpixGrid),
}

impl Grid {
    /// The grid as a trait object.
    pub fn as_dyn(&self) -> &dyn SphericalGrid {
        match self {
            Grid::AzEl(g) => g,
            Grid::Healpix(g) => g,
        }
    }

    /// Recognises the grid that a list of directions (radians, `[az, el]`) samples at its
    /// cell centres, in any order: a full-sphere azimuth/elevation grid or a HEALPix grid.
    /// Returns the grid and, for each input direction, the index of its cell.
    /// Directions must match cell centres to `tol_rad`.
    pub fn from_directions(dirs: &[[f64; 2]], tol_rad: f64) -> Result<(Grid, Vec<usize>)> {
        if dirs.is_empty() {
            return Err(LobesError::UnrecognisedDirections("no directions".into()));
        }
        if let Some(bad) = dirs
            .iter()
            .position(|d| !d[0].is_finite() || !d[1].is_finite())
        {
            return Err(LobesError::UnrecognisedDirections(format!(
                "direction {bad} is not finite"
            )));
        }
        let n = dirs.len();
        let mut tried = Vec::new();
        // HEALPix: n = 12 nside².
        let nside = ((n as f64 / 12.0).sqrt()).round() as usize;
        if nside >= 1 && 12 * nside * nside == n && nside.is_power_of_two() {
            let g = HealpixGrid::new(nside)?;
            if let Some(perm) = match_cells(&g, dirs, tol_rad) {
                return Ok((Grid::Healpix(g), perm));
            }
            tried.push(format!("HEALPix nside {nside}"));
        }
        // Azimuth/elevation: count distinct elevations.
        let mut els: Vec<f64> = dirs.iter().map(|d| d[1]).collect();
        els.sort_by(f64::total_cmp);
        els.dedup_by(|a, b| (*a - *b).abs() <= tol_rad);
        let n_el = els.len();
        if n_el >= 2 && n.is_multiple_of(n_el) {
            let n_az = n / n_el;
            // Lower edge of column 0: from the smallest azimuth centre.
            let d_az = 2.0 * PI / n_az as f64;
            let min_az = dirs
                .iter()
                .map(|d| (d[0] + PI).rem_euclid(2.0 * PI) - PI)
                .fold(f64::INFINITY, f64::min);
            let start = min_az - 0.5 * d_az;
            if let Ok(g) = AzElGrid::with_start(n_az, n_el, start) {
                if let Some(perm) = match_cells(&g, dirs, tol_rad) {
                    return Ok((Grid::AzEl(g), perm));
                }
            }
            tried.push(format!("azimuth/elevation {n_az}x{n_el}"));
        }
        Err(LobesError::UnrecognisedDirections(format!(
            "{n} directions are not the cell centres of a full-sphere grid (tried: {})",
            if tried.is_empty() {
                "none fit the count".to_string()
            } else {
                tried.join(", ")
            }
        )))
    }
}

/// Maps each direction to the grid cell whose centre it is; None unless every cell is
/// hit exactly once within `tol`.
fn match_cells(g: &dyn SphericalGrid, dirs: &[[f64; 2]], tol: f64) -> Option<Vec<usize>> {
    if dirs.len() != g.len() {
        return None;
    }
    let mut seen = vec![false; g.len()];
    let mut perm = Vec::with_capacity(dirs.len());
    for d in dirs {
        let d = Direction::new(d[0], d[1]);
        let c = g.locate(d);
        if seen[c] || g.centre(c).angle_to(d) > tol {
            return None;
        }
        seen[c] = true;
        perm.push(c);
    }
    Some(perm)
}
