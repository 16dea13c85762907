//! A stereo rig described either way: the OpenCV model ([`StereoRig`], a JSON
//! calibration) or two DLT cameras ([`DltRig`], easyWand's coefficient file). Both
//! triangulate a pixel pair into a point with the covariance of eq. 3.47.

use super::dlt::DltRig;
use super::pixels::PixelPair;
use super::triangulate::{PixelCovariance, StereoRig, TriangulatedPoint};
use super::Calibration;
use crate::error::{DeformError, Result};
use std::path::Path;

/// A calibrated stereo pair.
#[derive(Clone, Debug, PartialEq)]
pub enum Rig {
    /// OpenCV model, rectified; points in the left camera frame.
    OpenCv(Box<StereoRig>),
    /// DLT cameras 1 and 2; points in the calibration's world frame.
    Dlt(DltRig),
}

impl Rig {
    /// Reads a calibration: `.json` → OpenCV model; any other file (`.csv`, `.txt`) →
    /// DLT coefficients, columns 1 and 2 as left and right.
    pub fn read(path: &Path) -> Result<Self> {
        let json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        if json {
            let cal = Calibration::read(path)?;
            let rig = StereoRig::new(cal).map_err(|e| {
                DeformError::bad_file(path, "calibration", format!("rectifying the rig: {e}"))
            })?;
            Ok(Rig::OpenCv(Box::new(rig)))
        } else {
            Ok(Rig::Dlt(DltRig::read(path, [0, 1])?))
        }
    }

    /// The frame the points come out in, in words.
    pub fn frame(&self) -> &'static str {
        match self {
            Rig::OpenCv(_) => "left camera frame",
            Rig::Dlt(_) => "DLT calibration frame",
        }
    }

    /// Triangulates one pixel pair (see [`StereoRig::triangulate`], [`DltRig::triangulate`]).
    pub fn triangulate(
        &self,
        l: [f64; 2],
        r: [f64; 2],
        pc: &PixelCovariance,
    ) -> Result<TriangulatedPoint> {
        match self {
            Rig::OpenCv(rig) => rig.triangulate(l, r, pc),
            Rig::Dlt(rig) => rig.triangulate(l, r, pc),
        }
    }

    /// Checks pixels against the images: inside the calibration's image size for the
    /// OpenCV model (see [`super::check_pixels_in_image`]); a DLT file has no image
    /// size, so only finite values (checked when read) are required there.
    pub fn check_pixels(
        &self,
        path: &Path,
        rows: impl IntoIterator<Item = (Option<usize>, PixelPair)>,
    ) -> Result<()> {
        match self {
            Rig::OpenCv(rig) => super::check_pixels_in_image(path, &rig.calibration, rows),
            Rig::Dlt(_) => Ok(()),
        }
    }
}
