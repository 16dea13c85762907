//! One beampattern task: a fitted shape at one frequency (Helmholtz FEM, monopole at the
//! moved ear-canal point; by reciprocity the receiver beampattern).
//!
//! The grid of a task depends only on the shape, its frequency and the job's
//! resolution ([`GridResolution`]), so a task gives the same result whether the tasks
//! run together, in shards, or after a resume: with `nodes_per_wavelength` each
//! frequency has its own grid (spacing λ_f/ppw, PML for λ_f); with `grid_mm` every
//! frequency shares one grid (that spacing, PML for the lowest frequency).

use super::config::{Acoustics, GridResolution};
use acoustics::beampattern::{Boundary, HexShape};
use acoustics::cutcell::CutParams;
use anyhow::{Context, Result};
use lobes::grid::{AzElGrid, SphericalGrid};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// A shape's smooth surface, as the cut-cell boundary takes it.
pub type Triangles = Vec<[[f64; 3]; 3]>;

/// The smooth surfaces of the shapes a run's solves share: each shape file's surface
/// ([`shape_triangles`], a pure function of the file) is extracted once for all its
/// frequencies instead of once per solve; the `capacity` most recently extracted are
/// kept.
pub struct SurfaceCache {
    capacity: usize,
    entries: Mutex<VecDeque<(PathBuf, Arc<Triangles>)>>,
}

impl SurfaceCache {
    /// A cache of at most `capacity` surfaces (at least one).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            entries: Mutex::new(VecDeque::new()),
        }
    }

    /// The surface of `shape_h5`, extracted by `extract` if it is not held. The lock is
    /// held while extracting, so a second solve of the same shape waits for it rather
    /// than extracting it again.
    fn get_or_extract(
        &self,
        shape_h5: &Path,
        extract: impl FnOnce() -> Result<Triangles>,
    ) -> Result<Arc<Triangles>> {
        let mut entries = self.entries.lock().expect("surface cache lock");
        if let Some((_, s)) = entries.iter().find(|(p, _)| p == shape_h5) {
            return Ok(Arc::clone(s));
        }
        let s = Arc::new(extract()?);
        entries.push_back((shape_h5.to_path_buf(), Arc::clone(&s)));
        while entries.len() > self.capacity {
            entries.pop_front();
        }
        Ok(s)
    }
}

/// What one solve reports (the beampattern task's record).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct SolveRecord {
    pub frame: usize,
    pub frequency_hz: f64,
    pub unknowns: usize,
    pub iterations: usize,
    pub residual: f64,
    pub seconds: f64,
}

/// The direction grid of a job (cell centres of an equal-angle az/el grid).
pub fn direction_grid(a: &Acoustics) -> Result<AzElGrid> {
    let n_az = (360.0 / a.direction_step_deg).round() as usize;
    let n_el = (180.0 / a.direction_step_deg).round() as usize;
    Ok(AzElGrid::new(n_az, n_el)?)
}

/// The frequencies the grid of a task at `frequency_hz` is sized for, and its nodes
/// per wavelength at the highest of them (the arguments of `Scene::from_hex_mesh`).
fn grid_for(a: &Acoustics, frequency_hz: f64) -> (Vec<f64>, f64) {
    match a.resolution {
        GridResolution::NodesPerWavelength(_) | GridResolution::NodesPerWavelengthCapped { .. } => {
            (vec![frequency_hz], a.nodes_per_wavelength_at(frequency_hz))
        }
        GridResolution::Spacing(h) => {
            let f_max = a.frequencies_hz.iter().cloned().fold(0.0, f64::max);
            (
                a.frequencies_hz.clone(),
                acoustics::grid::SPEED_OF_SOUND / f_max / h,
            )
        }
    }
}

/// Estimated solver memory of one shape's grid for each frequency of `a`, in its order,
/// bytes (before allocating any).
pub fn memory_estimates(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    source: [f64; 3],
    a: &Acoustics,
) -> Result<Vec<u64>> {
    a.frequencies_hz
        .iter()
        .map(|&f| {
            let (sized_for, ppw) = grid_for(a, f);
            Ok(acoustics::beampattern::Scene::estimate_hex_shape(
                &HexShape::monopole(nodes, elements, source),
                &sized_for,
                ppw,
                a.margin_for(&sized_for),
            )?)
        })
        .collect()
}

/// Estimated solver memory of the largest of one shape's grids, bytes (before
/// allocating any).
pub fn memory_estimate(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    source: [f64; 3],
    a: &Acoustics,
) -> Result<u64> {
    Ok(memory_estimates(nodes, elements, source, a)?
        .into_iter()
        .max()
        .unwrap_or(0))
}

/// `pinna beampattern`: the source (or patch centre) must lie near the geometry read,
/// checked before any grid is built (a metres flag given millimetres is named).
pub fn check_source_near(
    flag: &str,
    point_m: [f64; 3],
    nodes: &[[f64; 3]],
    surface: &[[[f64; 3]; 3]],
) -> Result<()> {
    let points = nodes
        .iter()
        .copied()
        .chain(surface.iter().flatten().copied());
    deform::limits::check_point_near(point_m, points)
        .map_err(|why| anyhow::anyhow!("{flag} (metres): {why}"))
}

/// One solve of the undeformed CT ear (its solid box, the ear-canal source) against
/// the memory budget, before any fit: the error names the budget key and the CT's voxel
/// size and extent (a CT in the wrong unit shows here as an absurd extent).
pub fn check_solve_memory(
    volume: &deform::Volume,
    cycle: &super::config::Cycle,
    a: &Acoustics,
) -> Result<()> {
    let Some((lo, hi)) = volume.solid_bounding_box() else {
        return Ok(());
    };
    let corners: Vec<[f64; 3]> = (0..8)
        .map(|c| {
            [
                if c & 1 == 0 { lo[0] } else { hi[0] },
                if c & 2 == 0 { lo[1] } else { hi[1] },
                if c & 4 == 0 { lo[2] } else { hi[2] },
            ]
        })
        .collect();
    let one = memory_estimate(&corners, &[[0, 1, 3, 2, 4, 5, 7, 6]], cycle.ear_canal_m, a)
        .with_context(|| format!("{}: estimating one solve's grid", cycle.ct.display()))?;
    if one > a.memory_bytes {
        let extent: Vec<String> = (0..3)
            .map(|d| format!("{:.1}", (hi[d] - lo[d]) * 1e3))
            .collect();
        anyhow::bail!(
            "acoustics.memory_gb: one solve needs ≈ {} for the ear of {} ({} mm across, voxel {} m), the budget is {}; raise memory_gb or coarsen the grid (max_grid_mm, nodes_per_wavelength or grid_mm; the default is the validated one) (or check the CT's voxel size)",
            deform::limits::human_bytes(one as f64),
            cycle.ct.display(),
            extent.join(" × "),
            volume.voxel_size_m,
            deform::limits::human_bytes(a.memory_bytes as f64)
        );
    }
    Ok(())
}

/// Solves the shape in `shape_h5` (deformed nodes) at `frequency_hz` and writes the
/// far field on the job's direction grid to `target` (plain HDF5 beampattern); the
/// shape's smooth surface comes from `surfaces`.
#[allow(clippy::too_many_arguments)]
pub fn solve_task(
    shape_h5: &Path,
    frame: usize,
    source_m: [f64; 3],
    frequency_hz: f64,
    a: &Acoustics,
    target: &Path,
    surfaces: &SurfaceCache,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<SolveRecord> {
    let t = std::time::Instant::now();
    let shape = deform::mesh_io::read_mesh_hdf5(shape_h5)?;
    let (sized_for, ppw) = grid_for(a, frequency_hz);
    let surface = if a.boundary == "cut" {
        surfaces
            .get_or_extract(shape_h5, || {
                shape_triangles(
                    &shape.nodes,
                    &shape.elements,
                    shape.displacement.as_deref(),
                    &shape_h5.display().to_string(),
                )
            })
            .with_context(|| format!("frame {frame}: smooth surface of {}", shape_h5.display()))?
    } else {
        Arc::new(Vec::new())
    };
    let boundary = if a.boundary == "cut" {
        Boundary::CutCell {
            surface: &surface,
            params: CutParams::default(),
        }
    } else {
        Boundary::Staircase
    };
    let scene = acoustics::beampattern::Scene::from_hex_shape(
        HexShape {
            nodes: &shape.nodes,
            elements: &shape.elements,
            source_m,
            excitation: acoustics::source::Excitation::Monopole,
            boundary,
        },
        &sized_for,
        ppw,
        a.margin_for(&sized_for),
        a.memory_bytes,
    )
    .with_context(|| format!("frame {frame}: acoustic grid of {}", shape_h5.display()))?;
    let grid = direction_grid(a)?;
    let directions: Vec<[f64; 2]> = grid.centres().iter().map(|d| [d.az, d.el]).collect();
    let solver = acoustics::helmholtz::SolverParams {
        memory_limit_bytes: a.memory_bytes,
        ..Default::default()
    };
    let (bp, infos) = scene
        .beampattern(&[frequency_hz], &directions, &solver, &mut |_, it, r| {
            progress(it, r)
        })
        .with_context(|| format!("frame {frame}: solve at {:.1} kHz", frequency_hz / 1e3))?;
    acoustics::sofa::write_hdf5(target, &bp)?;
    let info = &infos[0];
    Ok(SolveRecord {
        frame,
        frequency_hz,
        unknowns: info.unknowns,
        iterations: info.iterations,
        residual: info.residual,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The smooth surface of a voxel shape — deform's marching surface of the voxel model
/// with the widest smoothing that keeps the model's topology
/// ([`deform::surface::acoustic_shape_surface`]: σ = ½ voxel unless a wall would open),
/// moved with the fit's displacement U through its embedding — as triangles for the
/// cut-cell boundary. `nodes` are the deformed nodes, `displacement` U (none: the rest
/// shape). A surface whose topology still differs from the voxel model's is used, with a
/// warning on stderr naming `what`.
pub fn shape_triangles(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    displacement: Option<&[[f64; 3]]>,
    what: &str,
) -> Result<Vec<[[f64; 3]; 3]>> {
    let zero = vec![[0.0; 3]; nodes.len()];
    let u = displacement.unwrap_or(&zero);
    let rest: Vec<[f64; 3]> = nodes
        .iter()
        .zip(u)
        .map(|(x, u)| [x[0] - u[0], x[1] - u[1], x[2] - u[2]])
        .collect();
    let found = deform::surface::acoustic_shape_surface(&rest, elements, u)?;
    if !found.topology_matches() {
        eprintln!(
            "warning: {what}: the smooth surface (σ = {} voxel) has Euler characteristic {} but \
             the voxel model's boundary has {} at every smoothing tried: thin walls or gaps \
             differ from the voxels; the beampattern may depend on the grid",
            found.sigma_voxels, found.euler, found.voxel_euler
        );
    }
    let surf = found.surface;
    Ok(surf
        .triangles
        .iter()
        .map(|t| t.map(|v| surf.vertices[v]))
        .collect())
}

/// The coarsest resolution at which the cut-cell boundary meets issue 14's BEM bar
/// (≤ 1 dB RMS, −3 dB mainlobe IoU ≥ 0.85) on the thin-walled cavity at 60 and 80 kHz,
/// both sources (BENCHMARKS.md, "Cut-cell boundary"). It is *not* a validation on ear
/// geometry: on the phantom pinna 12 nodes/λ moves up to 0.88 dB against 1.5× finer.
pub const BEM_BAR_PPW: f64 = 12.0;

/// Worst RMS dB of the 0.3 mm phantom pinna's pattern (instant 4, its source) against
/// 1.5× finer (or the finest run), per nodes per wavelength: 8 vs 12 (70 kHz), 12 vs 18
/// (60, 70, 80 kHz), 16 vs 24 (70 kHz), 18 vs 27 (60, 70, 80 kHz), 21 vs 27 (60 kHz)
/// (BENCHMARKS.md, `scripts/bench_phantom_cutcell.sh`).
const PHANTOM_RMS_DB: [(f64, f64); 5] = [
    (8.0, 1.02),
    (12.0, 0.88),
    (16.0, 0.56),
    (18.0, 0.43),
    (21.0, 0.28),
];

/// The default resolution's nodes per wavelength, and the least with which the
/// self-convergence goal of issue 14 (≤ 0.5 dB RMS, −3 dB mainlobe IoU ≥ 0.9, peak level
/// within 3 % against 1.5× finer) was met on ear geometry at 75–80 kHz: the phantom pinna
/// (0.3 and 0.1 mm, four instants) and the bat head (BENCHMARKS.md, "A validated rule").
pub const VALIDATED_PPW: f64 = 18.0;

/// The default resolution's largest spacing, m (0.25 mm; it binds below 76 kHz). The
/// phantom's thin walls (0.3–0.5 mm) set it, not the wavelength: at 0.272 mm the goal was
/// missed at 70 kHz (instant 1: 0.48 dB, level 4.3 % against 1.5× finer) and met with a
/// thin margin at 65 kHz (0.42 dB), while 0.25 mm and finer met it at 60–75 kHz.
pub const VALIDATED_MAX_SPACING_M: f64 = 0.25e-3;

/// The band the rule was validated in, Hz (the thesis's 60–80 kHz).
pub const VALIDATED_BAND_HZ: [f64; 2] = [60e3, 80e3];

/// Worst RMS dB of the rule's phantom patterns against 1.5× finer (60 kHz, instant 0).
const RULE_WORST_RMS_DB: f64 = 0.32;

/// The first cap tried, 0.272 mm, and its worst RMS dB against 1.5× finer (70 kHz,
/// instant 1: the goal missed).
const REJECTED_SPACING_M: f64 = 0.2725e-3;
const REJECTED_SPACING_RMS_DB: f64 = 0.48;

/// The least nodes per wavelength and the largest spacing (m) of the grids of a sweep in
/// which frequency f gets [`acoustics::grid::nodes_per_wavelength_at`]`(f, ppw,
/// max_spacing_m)` (what [`resolution_check`] reads).
pub fn sweep_resolution(
    frequencies_hz: &[f64],
    ppw: f64,
    max_spacing_m: Option<f64>,
) -> (f64, f64) {
    let at = |f: f64| acoustics::grid::nodes_per_wavelength_at(f, ppw, max_spacing_m);
    let spacing = |f: f64| acoustics::grid::SPEED_OF_SOUND / f / at(f);
    let ppw_min = frequencies_hz
        .iter()
        .map(|&f| at(f))
        .fold(f64::INFINITY, f64::min);
    let h_max = frequencies_hz
        .iter()
        .map(|&f| spacing(f))
        .fold(0.0, f64::max);
    (ppw_min, h_max)
}

/// Worst RMS dB against the BEM peer on the thin-walled cavity, per nodes per
/// wavelength (BENCHMARKS.md, `scripts/bench_shell_fem_bem.sh`).
const CAVITY_RMS_DB: [(f64, f64); 4] = [(8.0, 1.38), (12.0, 0.46), (16.0, 0.24), (20.0, 0.17)];

/// What the convergence tables say of a resolution ([`resolution_check`]): the
/// `acoustic_resolution` of `summary.json` and the `resolution` of `pinna beampattern
/// --json`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ResolutionCheck {
    /// Grid nodes per wavelength, the least over the job's grids.
    pub nodes_per_wavelength: f64,
    /// `"cut"` or `"staircase"`.
    pub boundary: String,
    /// At least [`VALIDATED_PPW`] at a spacing of at most [`VALIDATED_MAX_SPACING_M`]
    /// on every grid, with the cut boundary.
    pub validated_on_ear_geometry: bool,
    /// [`VALIDATED_PPW`].
    pub validated_nodes_per_wavelength: f64,
    /// The largest spacing of the job's grids, mm (absent in files of versions that did
    /// not record it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_mm: Option<f64>,
    /// [`VALIDATED_MAX_SPACING_M`] in mm (absent as above).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validated_max_spacing_mm: Option<f64>,
    /// At least [`BEM_BAR_PPW`] with the cut boundary.
    pub meets_bem_bar_on_thin_cavity: bool,
    /// [`BEM_BAR_PPW`].
    pub bem_bar_nodes_per_wavelength: f64,
    /// Worst RMS error against the BEM peer on the thin-walled cavity at the nearest
    /// measured resolution not above this one, dB; `None` (null) below the measured
    /// range or with the staircase boundary.
    pub predicted_rms_db_thin_cavity: Option<f64>,
    /// Worst RMS change of the phantom pinna's pattern against 1.5× finer at the nearest
    /// measured resolution not above this one, dB; `None` as above.
    pub measured_rms_db_phantom_vs_finer: Option<f64>,
    /// The verdict in words.
    pub note: String,
}

/// What the convergence tables say of a resolution whose grids have at least `ppw` nodes
/// per wavelength and at most `spacing_m` spacing ([`sweep_resolution`]) for `frequencies_hz`
/// (validated only inside [`VALIDATED_BAND_HZ`]; a `None`
/// prediction below the measured range).
pub fn resolution_check(
    ppw: f64,
    spacing_m: f64,
    frequencies_hz: &[f64],
    boundary: &str,
) -> ResolutionCheck {
    let cut = boundary == "cut";
    // the error measured at the nearest resolution not above ppw (conservative)
    let measured = |table: &[(f64, f64)]| {
        table
            .iter()
            .rev()
            .find(|(p, _)| *p <= ppw + 1e-9)
            .map(|(_, e)| *e)
            .filter(|_| cut)
    };
    let meets = cut && ppw >= BEM_BAR_PPW - 1e-9;
    let fine_enough = spacing_m <= VALIDATED_MAX_SPACING_M * (1.0 + 1e-9);
    let f_lo = frequencies_hz.iter().cloned().fold(f64::INFINITY, f64::min);
    let f_hi = frequencies_hz.iter().cloned().fold(0.0, f64::max);
    let in_band =
        f_lo >= VALIDATED_BAND_HZ[0] * (1.0 - 1e-9) && f_hi <= VALIDATED_BAND_HZ[1] * (1.0 + 1e-9);
    let rule = cut && ppw >= VALIDATED_PPW - 1e-9;
    let validated = rule && fine_enough && in_band;
    let note = if !cut {
        "the staircase boundary is first order: accurate on spheres only, several dB off on ear geometry".to_string()
    } else if validated {
        "meets the self-convergence goal on ear geometry against 1.5× finer grids (≤ 0.5 dB RMS, mainlobe IoU ≥ 0.9, level within 3 %): the phantom pinna at 60–80 kHz (0.3 mm: instants 0, 1, 2, 5, 6 at 60, 65, 70, 75 and 80 kHz, worst 0.32 dB, IoU 0.96, level 2.4 %; 0.1 mm: instant 4 at 80 kHz, 0.08 dB) and the bat head at 80 kHz (source 0.95 mm from the right pinna: 0.11 dB; at 60 kHz the rule is finer than the 21 nodes/λ that met the goal on it; not run at 65–75 kHz); within 0.2 dB RMS (mainlobe IoU ≥ 0.92, peak 0°) of the bempp-cl BEM on the same surfaces: the phantom at 60 and 80 kHz and the bat head at 80 kHz (BENCHMARKS.md, \"A validated rule\")".to_string()
    } else if rule && fine_enough {
        format!(
            "validated at {:.0}–{:.0} kHz only: {:.1}–{:.1} kHz was not measured on ear geometry (the rule's grids there are not checked against finer ones)",
            VALIDATED_BAND_HZ[0] / 1e3,
            VALIDATED_BAND_HZ[1] / 1e3,
            f_lo / 1e3,
            f_hi / 1e3
        )
    } else if rule {
        format!(
            "{:.3} mm spacing is coarser than the {:.3} mm validated on ear geometry: the phantom's thin walls need it (0.272 mm, 18 nodes/λ at 70 kHz: 0.48 dB and the peak level 4.3 % off against 1.5× finer; BENCHMARKS.md)",
            spacing_m * 1e3,
            VALIDATED_MAX_SPACING_M * 1e3
        )
    } else if meets {
        "meets the BEM bar on the thin-walled cavity; not validated on ear geometry: on the 0.3 mm phantom pinna the pattern moves up to 0.88 dB at 12 and 0.56 dB at 16 nodes/λ against 1.5× finer (BENCHMARKS.md)".to_string()
    } else {
        "below the resolution that meets the BEM bar on the thin-walled cavity, and not validated on ear geometry".to_string()
    };
    ResolutionCheck {
        nodes_per_wavelength: ppw,
        boundary: boundary.to_string(),
        validated_on_ear_geometry: validated,
        validated_nodes_per_wavelength: VALIDATED_PPW,
        spacing_mm: Some(spacing_m * 1e3),
        validated_max_spacing_mm: Some(VALIDATED_MAX_SPACING_M * 1e3),
        meets_bem_bar_on_thin_cavity: meets,
        bem_bar_nodes_per_wavelength: BEM_BAR_PPW,
        predicted_rms_db_thin_cavity: measured(&CAVITY_RMS_DB),
        // the rule's own measurements where the rule applies: its worst case, or the
        // rejected 0.272 mm cap's where the spacing is what fails
        measured_rms_db_phantom_vs_finer: if rule && fine_enough {
            Some(RULE_WORST_RMS_DB)
        } else if rule && spacing_m <= REJECTED_SPACING_M * (1.0 + 1e-9) {
            Some(REJECTED_SPACING_RMS_DB)
        } else {
            measured(&PHANTOM_RMS_DB)
        },
        note,
    }
}

/// The resolution check of a job's acoustic settings (every frequency's grid).
pub fn job_resolution_check(a: &Acoustics) -> ResolutionCheck {
    resolution_check(
        a.nodes_per_wavelength(),
        a.largest_spacing_m(),
        &a.frequencies_hz,
        &a.boundary,
    )
}

/// The stderr line for a resolution: a warning where it is not validated on ear
/// geometry, else a note saying what validated it.
pub fn resolution_warning(c: &ResolutionCheck) -> String {
    let note = &c.note;
    // 18, 4, 19.38: as given where it is a whole number
    let ppw = (c.nodes_per_wavelength * 100.0).round() / 100.0;
    let spacing = c
        .spacing_mm
        .map_or(String::new(), |h| format!(", spacing ≤ {h:.3} mm"));
    let rule = format!(
        "{VALIDATED_PPW} nodes/λ and a spacing of at most {:.3} mm with the cut boundary",
        VALIDATED_MAX_SPACING_M * 1e3
    );
    if c.validated_on_ear_geometry {
        return format!("note: {ppw} nodes/λ{spacing}, cut boundary: {note}");
    }
    let db = |e: Option<f64>| e.map(|e| format!("≈ {e:.2} dB RMS"));
    let phantom = db(c.measured_rms_db_phantom_vs_finer)
        .unwrap_or_else(|| "more than 1 dB (not measured below 8 nodes/λ)".into());
    let cavity = db(c.predicted_rms_db_thin_cavity)
        .unwrap_or_else(|| "more than 1.4 dB (not measured below 8 nodes/λ)".into());
    if c.boundary != "cut" {
        return format!(
            "warning: {ppw} nodes/λ with the {} boundary is not validated ({note}); validated on ear geometry: {rule}",
            c.boundary
        );
    }
    format!(
        "warning: {ppw} nodes/λ{spacing} is not the resolution validated on ear geometry ({rule}): {note}; error the convergence tables give at this resolution: phantom pinna against a finer grid {phantom}, thin-walled cavity against the BEM peer {cavity}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const BAND: [f64; 2] = VALIDATED_BAND_HZ;

    /// The check reads the convergence tables: validated from the rule's resolution and
    /// spacing on, with the cut boundary only; below it, the phantom's measured error at
    /// the nearest resolution not above.
    #[test]
    fn resolution_check_follows_the_tables() {
        let h = VALIDATED_MAX_SPACING_M;
        assert!(resolution_check(VALIDATED_PPW, h, &BAND, "cut").validated_on_ear_geometry);
        assert!(!resolution_check(VALIDATED_PPW, h, &BAND, "staircase").validated_on_ear_geometry);
        // 18 nodes/λ at 70 kHz is coarser than the spacing the thin walls need
        let coarse = acoustics::grid::SPEED_OF_SOUND / 70e3 / 18.0;
        let c = resolution_check(VALIDATED_PPW, coarse, &BAND, "cut");
        assert!(!c.validated_on_ear_geometry);
        assert!(c.note.contains("0.272 mm"), "{}", c.note);
        assert_eq!(
            c.measured_rms_db_phantom_vs_finer,
            Some(REJECTED_SPACING_RMS_DB)
        );
        // the rule itself reports its own worst case, and outside 60–80 kHz it is not
        // validated (not measured there)
        let c = resolution_check(VALIDATED_PPW, h, &BAND, "cut");
        assert_eq!(c.measured_rms_db_phantom_vs_finer, Some(RULE_WORST_RMS_DB));
        let c = resolution_check(VALIDATED_PPW, h, &[40e3, 80e3], "cut");
        assert!(!c.validated_on_ear_geometry);
        assert!(c.note.contains("not measured"), "{}", c.note);
        assert!(
            !resolution_check(VALIDATED_PPW, 0.2e-3, &[60e3, 120e3], "cut")
                .validated_on_ear_geometry
        );
        let c = resolution_check(14.0, 0.2e-3, &BAND, "cut");
        assert!(!c.validated_on_ear_geometry);
        assert!(c.meets_bem_bar_on_thin_cavity);
        assert_eq!(c.measured_rms_db_phantom_vs_finer, Some(0.88));
        assert_eq!(
            resolution_check(6.0, 1e-3, &BAND, "cut").measured_rms_db_phantom_vs_finer,
            None
        );
        assert!(
            resolution_warning(&resolution_check(12.0, 0.3e-3, &BAND, "cut"))
                .starts_with("warning:")
        );
        assert!(resolution_warning(&resolution_check(18.0, h, &BAND, "cut")).starts_with("note:"));
    }

    /// The default rule over 60–80 kHz: 0.25 mm (22.9 nodes/λ at 60 kHz, 19.6 at 70) up
    /// to 76 kHz, 18 nodes/λ above; so its least nodes per wavelength is 18 and its
    /// largest spacing the cap.
    #[test]
    fn the_default_rule_is_capped_below_76_khz() {
        let at = |f| {
            acoustics::grid::nodes_per_wavelength_at(
                f,
                VALIDATED_PPW,
                Some(VALIDATED_MAX_SPACING_M),
            )
        };
        assert!((at(60e3) - 343.0 / 60e3 / 0.25e-3).abs() < 1e-12);
        assert!((at(70e3) - 343.0 / 70e3 / 0.25e-3).abs() < 1e-12);
        assert_eq!(at(80e3), 18.0);
        let freqs = [60e3, 65e3, 70e3, 75e3, 80e3];
        let (p, h) = sweep_resolution(&freqs, VALIDATED_PPW, Some(VALIDATED_MAX_SPACING_M));
        assert_eq!(p, 18.0);
        assert!((h - VALIDATED_MAX_SPACING_M).abs() < 1e-18);
        assert!(resolution_check(p, h, &BAND, "cut").validated_on_ear_geometry);
        // without the cap, 18 nodes/λ is too coarse below 76 kHz
        let (p, h) = sweep_resolution(&freqs, VALIDATED_PPW, None);
        assert!(!resolution_check(p, h, &BAND, "cut").validated_on_ear_geometry);
    }

    /// The pipeline's grids follow the rule per frequency (what `solve_task`, the memory
    /// checks and `--dry-run` build on): capped at 60 kHz, λ/18 at 80 kHz.
    #[test]
    fn a_capped_job_builds_each_frequency_on_the_rules_grid() {
        let a = Acoustics {
            frequencies_hz: vec![60e3, 80e3],
            resolution: GridResolution::NodesPerWavelengthCapped {
                nodes_per_wavelength: VALIDATED_PPW,
                max_spacing_m: VALIDATED_MAX_SPACING_M,
            },
            margin_m: None,
            direction_step_deg: 5.0,
            boundary: "cut".into(),
            memory_bytes: 0,
        };
        let (sized_for, ppw) = grid_for(&a, 60e3);
        assert_eq!(sized_for, vec![60e3]);
        assert!((ppw - 343.0 / 60e3 / 0.25e-3).abs() < 1e-12, "{ppw}");
        assert_eq!(grid_for(&a, 80e3).1, 18.0);
        assert!(job_resolution_check(&a).validated_on_ear_geometry);
    }
}
