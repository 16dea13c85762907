//! Stereo cameras: calibration and the OpenCV camera model ([`calibration`]), Bouguet
//! rectification ([`rectify`]), triangulation with covariance (thesis 3.1.2, 3.3.3,
//! eq. 3.46–3.48, A.5; [`triangulate`]), landmark pixel files ([`pixels`]), DLT cameras
//! as easyWand/DLTdv write them ([`dlt`]), either rig behind one type ([`rig`]), and
//! tracks from DLTdv and DeepLabCut ([`tracks`]).
//!
//! Points are in the left camera frame (x right, y down, z along the view), metres, for
//! the OpenCV model, and in the calibration's world frame (its units) for a DLT rig.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod calibration;
pub mod dlt;
pub mod pixels;
pub mod rectify;
pub mod rig;
pub mod tracks;
pub mod triangulate;

#[cfg(test)]
mod tests;

pub use calibration::{Calibration, Camera};
pub use dlt::{DltCamera, DltRig};
pub use pixels::{
    check_pixels_in_image, parse_frame_pixel_pairs, parse_pixel_pairs, read_frame_pixel_pairs,
    read_pixel_pairs, triangulate_pairs, FramePixelPair, PixelPair,
};
pub use rectify::{stereo_rectify, Rectification};
pub use rig::{CameraPair, Rig};
pub use tracks::{read_observations, read_observations_pair, Tracks};
pub use triangulate::{
    monte_carlo_covariance, propagate, FrontalParallel, Pixel, PixelCovariance, StereoRig,
    Triangulated, TriangulatedPoint,
};
