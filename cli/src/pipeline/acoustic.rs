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
use std::path::Path;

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
        GridResolution::NodesPerWavelength(ppw) => (vec![frequency_hz], ppw),
        GridResolution::Spacing(h) => {
            let f_max = a.frequencies_hz.iter().cloned().fold(0.0, f64::max);
            (
                a.frequencies_hz.clone(),
                acoustics::grid::SPEED_OF_SOUND / f_max / h,
            )
        }
    }
}

/// Estimated solver memory of the largest of one shape's grids, bytes (before
/// allocating any).
pub fn memory_estimate(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    source: [f64; 3],
    a: &Acoustics,
) -> Result<u64> {
    let mut largest = 0;
    for &f in &a.frequencies_hz {
        let (sized_for, ppw) = grid_for(a, f);
        let bytes = acoustics::beampattern::Scene::estimate_hex_mesh(
            nodes, elements, source, &sized_for, ppw, a.margin_m,
        )?;
        largest = largest.max(bytes);
    }
    Ok(largest)
}

/// Solves the shape in `shape_h5` (deformed nodes) at `frequency_hz` and writes the
/// far field on the job's direction grid to `target` (plain HDF5 beampattern).
pub fn solve_task(
    shape_h5: &Path,
    frame: usize,
    source_m: [f64; 3],
    frequency_hz: f64,
    a: &Acoustics,
    target: &Path,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<SolveRecord> {
    let t = std::time::Instant::now();
    let shape = deform::mesh_io::read_mesh_hdf5(shape_h5)?;
    let (sized_for, ppw) = grid_for(a, frequency_hz);
    let surface = if a.boundary == "cut" {
        shape_triangles(&shape.nodes, &shape.elements, shape.displacement.as_deref())
            .with_context(|| format!("frame {frame}: smooth surface of {}", shape_h5.display()))?
    } else {
        Vec::new()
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
        a.margin_m,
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
/// (its defaults: σ = 1 voxel, vertices refined onto the smoothed field's iso-surface,
/// the surface the curvature measure uses), moved with the fit's displacement U through its
/// embedding — as triangles for the cut-cell boundary. `nodes` are the deformed nodes,
/// `displacement` U (none: the rest shape).
pub fn shape_triangles(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    displacement: Option<&[[f64; 3]]>,
) -> Result<Vec<[[f64; 3]; 3]>> {
    let zero = vec![[0.0; 3]; nodes.len()];
    let u = displacement.unwrap_or(&zero);
    let rest: Vec<[f64; 3]> = nodes
        .iter()
        .zip(u)
        .map(|(x, u)| [x[0] - u[0], x[1] - u[1], x[2] - u[2]])
        .collect();
    let surf = deform::surface::shape_surface(&rest, elements, u, &Default::default())?;
    Ok(surf
        .triangles
        .iter()
        .map(|t| t.map(|v| surf.vertices[v]))
        .collect())
}

/// The resolution at and above which the cut-cell boundary is validated: the coarsest
/// that meets issue 14's BEM bar (≤ 1 dB RMS, −3 dB mainlobe IoU ≥ 0.85) on the
/// thin-walled cavity at 60 and 80 kHz, both sources (BENCHMARKS.md, "Cut-cell boundary").
pub const VALIDATED_PPW: f64 = 12.0;

/// Worst RMS dB against the BEM peer on the thin-walled cavity, per nodes per
/// wavelength (BENCHMARKS.md, `scripts/bench_shell_fem_bem.sh`).
const CAVITY_RMS_DB: [(f64, f64); 4] = [(8.0, 1.38), (12.0, 0.46), (16.0, 0.24), (20.0, 0.17)];

/// Whether a resolution is validated, and the error the convergence tables predict for
/// it: `{nodes_per_wavelength, boundary, validated, validated_nodes_per_wavelength,
/// predicted_rms_db_thin_cavity, note}` (a null prediction below the measured range).
pub fn resolution_check(ppw: f64, boundary: &str) -> serde_json::Value {
    let cut = boundary == "cut";
    let predicted = if cut {
        // the error measured at the nearest resolution not above ppw (conservative)
        CAVITY_RMS_DB
            .iter()
            .rev()
            .find(|(p, _)| *p <= ppw + 1e-9)
            .map(|(_, e)| *e)
    } else {
        None
    };
    let validated = cut && ppw >= VALIDATED_PPW - 1e-9;
    let note = if !cut {
        "the staircase boundary is first order: validated on spheres only, several dB on ear geometry"
    } else if validated {
        "meets the BEM bar on the thin-walled cavity; on the phantom pinna the self-convergence goal is not reached (BENCHMARKS.md)"
    } else {
        "below the validated resolution"
    };
    serde_json::json!({
        "nodes_per_wavelength": ppw, "boundary": boundary, "validated": validated,
        "validated_nodes_per_wavelength": VALIDATED_PPW,
        "predicted_rms_db_thin_cavity": predicted, "note": note,
    })
}

/// The stderr warning for a resolution that is not validated (None if it is).
pub fn resolution_warning(ppw: f64, boundary: &str) -> Option<String> {
    let c = resolution_check(ppw, boundary);
    if c["validated"].as_bool() == Some(true) {
        return None;
    }
    let predicted = c["predicted_rms_db_thin_cavity"].as_f64().map_or(
        "more than 1.4 dB (not measured below 8 nodes/λ)".to_string(),
        |e| format!("≈ {e:.2} dB RMS"),
    );
    Some(format!(
        "warning: {ppw} nodes/λ with the {boundary} boundary is not validated ({}; validated: cut boundary at ≥ {VALIDATED_PPW} nodes/λ); predicted error against the BEM peer on the thin-walled cavity: {predicted}",
        c["note"].as_str().unwrap_or("")
    ))
}
