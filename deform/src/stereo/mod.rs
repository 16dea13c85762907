//! Stereo cameras: calibration and the OpenCV camera model ([`calibration`]), Bouguet
//! rectification ([`rectify`]), triangulation with covariance (thesis 3.1.2, 3.3.3,
//! eq. 3.46–3.48, A.5; [`triangulate`]) and landmark pixel files ([`pixels`]).
//!
//! Points are in the left camera frame (x right, y down, z along the view), metres.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod calibration;
pub mod pixels;
pub mod rectify;
pub mod triangulate;

#[cfg(test)]
mod tests;

pub use calibration::{Calibration, Camera};
pub use pixels::{
    check_pixels_in_image, parse_frame_pixel_pairs, parse_pixel_pairs, read_frame_pixel_pairs,
    read_pixel_pairs, triangulate_pairs, FramePixelPair, PixelPair,
};
pub use rectify::{stereo_rectify, Rectification};
pub use triangulate::{
    monte_carlo_covariance, propagate, FrontalParallel, PixelCovariance, StereoRig,
    TriangulatedPoint,
};
