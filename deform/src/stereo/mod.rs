//! Stereo cameras: calibration and the OpenCV camera model ([`calibration`]), Bouguet
//! rectification ([`rectify`]), triangulation with covariance (thesis 3.1.2, 3.3.3,
//! eq. 3.46–3.48, A.5; [`triangulate`]) and landmark pixel files ([`pixels`]).
//!
//! Points are in the left camera frame (x right, y down, z along the view), metres.

pub mod calibration;
pub mod pixels;
pub mod rectify;
pub mod triangulate;

#[cfg(test)]
mod tests;

pub use calibration::{Calibration, Camera};
pub use pixels::{parse_pixel_pairs, read_pixel_pairs, triangulate_pairs, PixelPair};
pub use rectify::{stereo_rectify, Rectification};
pub use triangulate::{
    monte_carlo_covariance, propagate, FrontalParallel, PixelCovariance, StereoRig,
    TriangulatedPoint,
};
