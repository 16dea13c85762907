//! One beampattern task: a fitted shape at one frequency (Helmholtz FEM, monopole at the
//! moved ear-canal point; by reciprocity the receiver beampattern).
//!
//! The acoustic grid is sized from the **highest frequency of the job** (spacing
//! `grid_m`) and the PML from the lowest, whichever frequency a task solves, so every
//! frequency of a shape is computed on the same grid whether the tasks run together,
//! in shards, or after a resume.

use super::config::Acoustics;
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

/// Nodes per wavelength at the highest frequency for the job's spacing.
fn nodes_per_wavelength(a: &Acoustics) -> f64 {
    let f_max = a.frequencies_hz.iter().cloned().fold(0.0, f64::max);
    acoustics::grid::SPEED_OF_SOUND / f_max / a.grid_m
}

/// Estimated solver memory of one shape's grid, bytes (before allocating it).
pub fn memory_estimate(
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
    source: [f64; 3],
    a: &Acoustics,
) -> Result<u64> {
    match acoustics::beampattern::Scene::from_hex_mesh(
        nodes,
        elements,
        source,
        &a.frequencies_hz,
        nodes_per_wavelength(a),
        a.margin_m,
        1,
    ) {
        Err(acoustics::error::AcousticsError::TooLarge { estimate_bytes, .. }) => {
            Ok(estimate_bytes)
        }
        Err(e) => Err(e.into()),
        Ok(scene) => Ok(scene.grid.memory_estimate()),
    }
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
    let scene = acoustics::beampattern::Scene::from_hex_mesh(
        &shape.nodes,
        &shape.elements,
        source_m,
        &a.frequencies_hz,
        nodes_per_wavelength(a),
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
