//! The pipeline behind `pinna cycle`, `pinna fit`, `pinna batch` and `pinna demo`:
//! config → plan of tasks → resumable run (fits, then beampattern solves) → collect
//! (SOFA per instant, lobes, statistics, figures, report).
//!
//! Output folder of one cycle:
//!
//! | path | what |
//! |---|---|
//! | `shapes/frame_NN.h5`, `.vtk` | fitted shape: `/nodes` (deformed, m), `/elements`, `/displacement` |
//! | `tasks/*.json` | one record per finished task, with its content key (resume) |
//! | `tasks/bp_fNNN_FFFFFHz.h5` | far field of one (frame, frequency) solve |
//! | `beampatterns/frame_NN.sofa` | beampattern of one instant, all frequencies (SOFA 2.1, FreeFieldDirectivityTF) |
//! | `theta_selection.json` | θ sweep per frame: RMS, smoothness, normalised curve, fit |
//! | `summary.json` | per-instant numbers and the KS test (deterministic; `summary::Summary`) |
//! | `timings.json` | seconds, iterations and unknowns per solve |
//! | `figures/*.png`, `*.svg`, `report.html` | figures and the report (`pinna cycle`, `pinna demo`) |

pub mod acoustic;
pub mod collect;
pub mod config;
pub mod engine;
pub mod estimate;
pub mod fitting;
#[cfg(test)]
mod fuzz_tests;
pub mod inputs;
pub mod lock;
pub mod progress;
pub mod store;
pub mod summary;
