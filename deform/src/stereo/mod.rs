//! Stereo cameras: calibration, projection, (later) triangulation with covariance
//! (thesis 3.1.2, eq. 3.46–3.48).

pub mod calibration;

pub use calibration::{Calibration, Camera};
