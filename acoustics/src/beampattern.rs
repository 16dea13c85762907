//! Beampatterns: complex far-field values per direction per frequency.
//!
//! Directions follow SOFA: azimuth counter-clockwise from +x in the horizontal (x, y)
//! plane, elevation from that plane towards +z; stored here in radians.
//! Time convention e^{−iωt}: the far field is u(r x̂) ≈ u∞(x̂) e^{ikr}/r.

use num_complex::Complex64;

/// The far-field pattern of one shape at several frequencies.
#[derive(Clone, Debug, PartialEq)]
pub struct Beampattern {
    /// Frequencies, hertz.
    pub frequencies_hz: Vec<f64>,
    /// Directions as `[azimuth, elevation]`, radians.
    pub directions_rad: Vec<[f64; 2]>,
    /// Far-field amplitude u∞, frequency-major: `values[f * directions.len() + d]`.
    pub values: Vec<Complex64>,
    /// Source position (the ear-canal point), metres, in the shape's frame.
    pub source_m: [f64; 3],
}

impl Beampattern {
    /// Far-field values at frequency index `f`.
    pub fn at_frequency(&self, f: usize) -> &[Complex64] {
        let n = self.directions_rad.len();
        &self.values[f * n..(f + 1) * n]
    }
}

use crate::cutcell::{CutGeometry, CutParams};
use crate::error::{AcousticsError, Result};
use crate::farfield::{direction, Cutoff, FarField};
use crate::grid::{Grid, GridSpec};
use crate::helmholtz::{solve, SolveInfo, SolverParams};
use crate::source::{Excitation, PatchFlux};
use crate::voxelize::fill_hex_mesh;

/// Default frequencies of a beampattern sweep, Hz (60, 65, 70, 75, 80 kHz).
pub const DEFAULT_FREQUENCIES_HZ: [f64; 5] = [60e3, 65e3, 70e3, 75e3, 80e3];

/// A voxelised shape on its acoustic grid, with the far-field cutoff, ready for a sweep.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Grid with tissue cells.
    pub grid: Grid,
    /// Far-field cutoff χ.
    pub cutoff: Cutoff,
    /// Reference point of the excitation, m: the monopole (ear-canal point) or the
    /// patch centre.
    pub source_m: [f64; 3],
    /// How the scene is excited.
    pub excitation: Excitation,
    /// For a patch, the faces and volume flux it selects on this grid.
    pub patch: Option<PatchFlux>,
    /// With [`Boundary::CutCell`], the cut cells and node copies of the surface.
    pub cut: Option<CutGeometry>,
}

/// How the sound-hard boundary of a shape enters the grid.
#[derive(Clone, Copy, Debug)]
pub enum Boundary<'a> {
    /// Conservative voxelisation of the hex mesh (every touched cell solid): a
    /// first-order staircase ([`crate::voxelize::fill_hex_mesh`]).
    Staircase,
    /// Cut cells against a closed triangle surface (metres, solid inside), second order
    /// ([`crate::cutcell`]); monopole sources only.
    CutCell {
        /// The surface, e.g. the shape's smooth embedded surface.
        surface: &'a [[[f64; 3]; 3]],
        /// Level-set resolution and fictitious-domain weight.
        params: CutParams,
    },
}

impl Boundary<'_> {
    /// `"staircase"` or `"cut-cell"` (the name used in reports).
    pub fn name(&self) -> &'static str {
        match self {
            Boundary::Staircase => "staircase",
            Boundary::CutCell { .. } => "cut-cell",
        }
    }
}

/// Progress of a sweep: frequency index, Krylov iteration, relative residual.
pub type SweepProgress<'a> = &'a mut dyn FnMut(usize, usize, f64);

impl Scene {
    /// Grid of spacing λ_max/ppw (λ_max at the highest frequency) around a hex mesh
    /// (nodes in metres, VTK-ordered 8-node elements) and the source, with an air margin
    /// of `margin_m`, PML on all faces; the mesh is voxelised conservatively. Refuses grids
    /// over `memory_limit_bytes` before allocating them, and a source in tissue/PML.
    /// A unit monopole at `source_m`; [`Scene::from_hex_shape`] takes any excitation.
    pub fn from_hex_mesh(
        nodes: &[[f64; 3]],
        elements: &[[usize; 8]],
        source_m: [f64; 3],
        frequencies_hz: &[f64],
        ppw: f64,
        margin_m: f64,
        memory_limit_bytes: u64,
    ) -> Result<Self> {
        let shape = HexShape::monopole(nodes, elements, source_m);
        Self::from_hex_shape(shape, frequencies_hz, ppw, margin_m, memory_limit_bytes)
    }

    /// As [`Scene::from_hex_mesh`] for a shape with its excitation: the grid's box holds
    /// the mesh and the reference point (monopole or patch centre); a monopole must lie
    /// in air, a patch must select at least one boundary face
    /// ([`Excitation::check`]).
    pub fn from_hex_shape(
        shape: HexShape<'_>,
        frequencies_hz: &[f64],
        ppw: f64,
        margin_m: f64,
        memory_limit_bytes: u64,
    ) -> Result<Self> {
        let HexShape {
            source_m,
            excitation,
            boundary,
            ..
        } = shape;
        excitation.validate(source_m)?;
        let (spec, lo, hi) = shape_spec(&shape, frequencies_hz, ppw, margin_m)?;
        let mut grid = Grid::new_checked(&spec, memory_limit_bytes)?;
        let (patch, cut) = match boundary {
            Boundary::Staircase => {
                fill_hex_mesh(&mut grid, shape.nodes, shape.elements)?;
                (excitation.check(&grid, source_m)?, None)
            }
            Boundary::CutCell { surface, params } => {
                if excitation != Excitation::Monopole {
                    return Err(AcousticsError::InvalidParameter {
                        name: "boundary",
                        value: "cut-cell".into(),
                        expected:
                            "a monopole source (velocity patches need the staircase boundary)",
                    });
                }
                let geo = CutGeometry::new(&grid, surface, params)?;
                grid.tissue.copy_from_slice(&geo.solid);
                geo.locate(&grid, source_m)?;
                (None, Some(geo))
            }
        };
        let cutoff = Cutoff::for_grid(&grid, lo, hi, spec.h)?;
        Ok(Self {
            grid,
            cutoff,
            source_m,
            excitation,
            patch,
            cut,
        })
    }

    /// The solver-memory estimate of [`Scene::from_hex_shape`]'s grid for `shape`, bytes,
    /// without allocating it.
    pub fn estimate_hex_shape(
        shape: &HexShape<'_>,
        frequencies_hz: &[f64],
        ppw: f64,
        margin_m: f64,
    ) -> Result<u64> {
        let (spec, _, _) = shape_spec(shape, frequencies_hz, ppw, margin_m)?;
        // A 1-byte limit makes the grid refuse itself, with its estimate, before
        // allocating anything.
        match Grid::new_checked(&spec, 1) {
            Err(crate::error::AcousticsError::TooLarge { estimate_bytes, .. }) => {
                Ok(estimate_bytes)
            }
            Err(e) => Err(e),
            Ok(grid) => Ok(grid.memory_estimate()),
        }
    }

    /// Solves at each frequency and evaluates u∞ on `directions_rad` ([azimuth, elevation]).
    pub fn beampattern(
        &self,
        frequencies_hz: &[f64],
        directions_rad: &[[f64; 2]],
        params: &SolverParams,
        progress: SweepProgress,
    ) -> Result<(Beampattern, Vec<SolveInfo>)> {
        self.beampattern_keeping(frequencies_hz, directions_rad, params, progress, None)
    }

    /// As [`Scene::beampattern`]; with `keep`, each frequency's [`FarField`] is pushed
    /// onto it (for a solution file, [`crate::solution`]).
    pub fn beampattern_keeping(
        &self,
        frequencies_hz: &[f64],
        directions_rad: &[[f64; 2]],
        params: &SolverParams,
        progress: SweepProgress,
        mut keep: Option<&mut Vec<FarField>>,
    ) -> Result<(Beampattern, Vec<SolveInfo>)> {
        freq_range(frequencies_hz)?;
        let dirs: Vec<[f64; 3]> = directions_rad
            .iter()
            .map(|d| direction(d[0], d[1]))
            .collect();
        let mut values = Vec::with_capacity(frequencies_hz.len() * dirs.len());
        let mut infos = Vec::new();
        for (fi, &f) in frequencies_hz.iter().enumerate() {
            let k = 2.0 * std::f64::consts::PI * f / self.grid.c;
            let sol = match &self.cut {
                Some(geo) => crate::cutcell::solve(
                    &self.grid,
                    geo,
                    k,
                    self.source_m,
                    params,
                    &mut |it, r| progress(fi, it, r),
                )?,
                None => self.excitation.with_source(self.source_m, |source| {
                    solve(&self.grid, k, source, params, &mut |it, r| {
                        progress(fi, it, r)
                    })
                })?,
            };
            let t_ff = std::time::Instant::now();
            let ff = FarField::new(&self.grid, &sol.u, k, &self.cutoff)?;
            values.extend(ff.eval_many(&dirs));
            let mut info = sol.info;
            info.farfield_seconds = t_ff.elapsed().as_secs_f64();
            infos.push(info);
            if let Some(keep) = keep.as_deref_mut() {
                keep.push(ff);
            }
        }
        Ok((
            Beampattern {
                frequencies_hz: frequencies_hz.to_vec(),
                directions_rad: directions_rad.to_vec(),
                values,
                source_m: self.source_m,
            },
            infos,
        ))
    }
}

fn freq_range(f: &[f64]) -> Result<(f64, f64)> {
    if f.is_empty() || f.iter().any(|v| !(*v > 0.0 && v.is_finite())) {
        return Err(crate::error::AcousticsError::InvalidParameter {
            name: "frequencies_hz",
            value: format!("{f:?}"),
            expected: "a non-empty list of positive frequencies",
        });
    }
    let lo = f.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = f.iter().cloned().fold(0.0, f64::max);
    Ok((lo, hi))
}

/// Grid spec of a shape: spacing λ_max/ppw, PML for λ_min, margin at least 6 cells,
/// around the box of the mesh, the cut-cell surface (if any) and the source; also that box.
fn shape_spec(
    shape: &HexShape<'_>,
    frequencies_hz: &[f64],
    ppw: f64,
    margin_m: f64,
) -> Result<(GridSpec, [f64; 3], [f64; 3])> {
    let (f_min, f_max) = freq_range(frequencies_hz)?;
    let h = crate::grid::SPEED_OF_SOUND / f_max / ppw;
    let mut lo = shape.source_m;
    let mut hi = shape.source_m;
    let mut grow = |p: &[f64; 3]| {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    };
    for e in shape.elements {
        for &id in e {
            if let Some(p) = shape.nodes.get(id) {
                grow(p);
            }
        }
    }
    if let Boundary::CutCell { surface, .. } = shape.boundary {
        surface.iter().flatten().for_each(&mut grow);
    }
    Ok((
        GridSpec::new(lo, hi, h, margin_m.max(6.0 * h), f_min),
        lo,
        hi,
    ))
}

/// A hex-mesh shape (nodes in metres, VTK-ordered 8-node elements) and its source.
#[derive(Clone, Copy, Debug)]
pub struct HexShape<'a> {
    pub nodes: &'a [[f64; 3]],
    pub elements: &'a [[usize; 8]],
    /// Reference point of the excitation, m: the monopole (ear-canal point) or the
    /// patch centre.
    pub source_m: [f64; 3],
    /// How the shape is excited ([`Excitation::Monopole`] for a receiver beampattern).
    pub excitation: Excitation,
    /// How its sound-hard boundary enters the grid.
    pub boundary: Boundary<'a>,
}

impl<'a> HexShape<'a> {
    /// The receiver case: a unit monopole at `source_m`, staircase boundary.
    pub fn monopole(nodes: &'a [[f64; 3]], elements: &'a [[usize; 8]], source_m: [f64; 3]) -> Self {
        HexShape {
            nodes,
            elements,
            source_m,
            excitation: Excitation::Monopole,
            boundary: Boundary::Staircase,
        }
    }
}

/// Grid resolution of a sweep and the memory allowed for one grid.
#[derive(Clone, Copy, Debug)]
pub struct SweepGrids {
    /// Nodes per wavelength **of each frequency**: frequency f is solved on its own grid
    /// of spacing λ_f/ppw with a PML sized for λ_f, so every frequency meets the same
    /// accuracy bar (the convergence tables are per nodes per wavelength) and the lower
    /// frequencies get coarser, smaller grids.
    pub ppw: f64,
    /// Largest spacing of any frequency's grid, m: frequency f gets
    /// [`crate::grid::nodes_per_wavelength_at`]`(f, ppw, max_spacing_m)` nodes per
    /// wavelength (`None`: λ_f/ppw at every frequency).
    pub max_spacing_m: Option<f64>,
    /// Air margin around the shape's box, m.
    pub margin_m: f64,
    /// Largest allowed solver-memory estimate of one grid, bytes.
    pub memory_limit_bytes: u64,
}

/// What [`sweep_hex_mesh`] reports per frequency, besides the solve.
#[derive(Clone, Debug)]
pub struct GridReport {
    pub frequency_hz: f64,
    pub cells: [usize; 3],
    pub h_m: f64,
    pub memory_estimate_bytes: u64,
    /// Seconds building the grid and voxelising the shape.
    pub voxelise_seconds: f64,
    /// Position of the grid's node (0, 0, 0), m.
    pub origin_m: [f64; 3],
    /// For a patch, the faces and volume flux it selects on this grid.
    pub patch: Option<PatchFlux>,
    /// Cut cells of a cut-cell boundary (0 for the staircase).
    pub cut_cells: usize,
    /// Extra unknowns of doubled nodes (0 for the staircase).
    pub extra_unknowns: usize,
}

/// The beampattern of a hex-mesh shape at each frequency, one grid per frequency
/// ([`SweepGrids`]). Every grid's memory estimate is checked against the limit before
/// the first solve, so an oversized sweep is refused without computing anything.
/// `on_grid` is called when a frequency's grid is ready (for progress reports). With
/// `keep`, each frequency's [`FarField`] is pushed onto it (for a solution file,
/// [`crate::solution`]).
#[allow(clippy::too_many_arguments)]
pub fn sweep_hex_mesh(
    shape: HexShape<'_>,
    frequencies_hz: &[f64],
    grids: SweepGrids,
    directions_rad: &[[f64; 2]],
    params: &SolverParams,
    on_grid: &mut dyn FnMut(&GridReport),
    progress: SweepProgress,
    mut keep: Option<&mut Vec<FarField>>,
) -> Result<(Beampattern, Vec<SolveInfo>, Vec<GridReport>)> {
    freq_range(frequencies_hz)?;
    shape.excitation.validate(shape.source_m)?;
    let source_m = shape.source_m;
    let ppw_at = |f: f64| crate::grid::nodes_per_wavelength_at(f, grids.ppw, grids.max_spacing_m);
    for &f in frequencies_hz {
        // The grid refuses itself (typed, with its sizes) before allocating anything
        // but its cell flags; no voxelisation happens here.
        let (spec, _, _) = shape_spec(&shape, &[f], ppw_at(f), grids.margin_m)?;
        Grid::new_checked(&spec, grids.memory_limit_bytes)?;
    }
    let mut values = Vec::new();
    let mut infos = Vec::new();
    let mut reports = Vec::new();
    for (fi, &f) in frequencies_hz.iter().enumerate() {
        let t = std::time::Instant::now();
        let scene = Scene::from_hex_shape(
            shape,
            &[f],
            ppw_at(f),
            grids.margin_m,
            grids.memory_limit_bytes,
        )?;
        let report = GridReport {
            frequency_hz: f,
            cells: scene.grid.n,
            h_m: scene.grid.h,
            memory_estimate_bytes: scene.grid.memory_estimate(),
            voxelise_seconds: t.elapsed().as_secs_f64(),
            origin_m: scene.grid.origin,
            patch: scene.patch,
            cut_cells: scene.cut.as_ref().map_or(0, |g| g.cut_cells),
            extra_unknowns: scene.cut.as_ref().map_or(0, |g| g.extra()),
        };
        on_grid(&report);
        let (bp, mut info) = scene.beampattern_keeping(
            &[f],
            directions_rad,
            params,
            &mut |_, it, r| progress(fi, it, r),
            keep.as_deref_mut(),
        )?;
        values.extend(bp.values);
        infos.append(&mut info);
        reports.push(report);
    }
    Ok((
        Beampattern {
            frequencies_hz: frequencies_hz.to_vec(),
            directions_rad: directions_rad.to_vec(),
            values,
            source_m,
        },
        infos,
        reports,
    ))
}
