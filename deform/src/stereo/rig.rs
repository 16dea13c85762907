//! A stereo rig described either way: the OpenCV model ([`StereoRig`], a JSON
//! calibration) or two DLT cameras ([`DltRig`], easyWand's coefficient file). Both
//! triangulate a pixel pair into a point with the covariance of eq. 3.47.

use super::dlt::DltRig;
use super::pixels::PixelPair;
use super::triangulate::{Pixel, PixelCovariance, StereoRig, Triangulated};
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

/// The two cameras of a rig of two or more that triangulate, numbered from 1 as the
/// tools number them (a DLT file's columns, DLTdv's `_cam<n>_` columns, a DeepLabCut
/// folder's camera files): left first. The default is cameras 1 and 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CameraPair {
    left: usize,
    right: usize,
}

impl Default for CameraPair {
    fn default() -> Self {
        CameraPair { left: 1, right: 2 }
    }
}

impl CameraPair {
    /// Cameras `left` and `right` (1-based, different).
    pub fn new(left: usize, right: usize) -> std::result::Result<Self, String> {
        if left == 0 || right == 0 || left == right {
            return Err(format!(
                "cameras {left} and {right}: expected two different camera numbers counted from 1 (e.g. 1,3)"
            ));
        }
        Ok(CameraPair { left, right })
    }

    /// Left and right camera, 1-based.
    pub fn numbers(self) -> [usize; 2] {
        [self.left, self.right]
    }

    /// Left and right camera, 0-based (column indices).
    pub fn indices(self) -> [usize; 2] {
        [self.left - 1, self.right - 1]
    }

    /// The larger of the two numbers: how many cameras a file must have at least.
    pub fn needs(self) -> usize {
        self.left.max(self.right)
    }

    /// Whether the pair is the default (cameras 1 and 2).
    pub fn is_default(self) -> bool {
        self == CameraPair::default()
    }
}

/// As `[left, right]`.
impl serde::Serialize for CameraPair {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.numbers().serialize(s)
    }
}

impl std::fmt::Display for CameraPair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cameras {} and {}", self.left, self.right)
    }
}

impl std::str::FromStr for CameraPair {
    type Err = String;
    /// `"1,3"` (left, right).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let n = |t: &str| t.parse::<usize>().ok();
        match parts.as_slice() {
            [l, r] => match (n(l), n(r)) {
                (Some(l), Some(r)) => CameraPair::new(l, r),
                _ => Err(format!("`{s}`: expected two camera numbers, e.g. 1,3")),
            },
            _ => Err(format!("`{s}`: expected two camera numbers, e.g. 1,3")),
        }
    }
}

impl Rig {
    /// Reads a calibration: `.json` → OpenCV model; any other file (`.csv`, `.txt`) →
    /// DLT coefficients, columns 1 and 2 as left and right.
    pub fn read(path: &Path) -> Result<Self> {
        Rig::read_pair(path, CameraPair::default())
    }

    /// [`Rig::read`] with the DLT columns of `cameras`; an OpenCV calibration holds one
    /// pair, so only the default is accepted for it.
    pub fn read_pair(path: &Path, cameras: CameraPair) -> Result<Self> {
        let json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        if json {
            if !cameras.is_default() {
                return Err(DeformError::bad_file(
                    path,
                    "cameras",
                    format!(
                        "{cameras} asked for, but an OpenCV calibration describes one stereo \
                         pair: expected cameras 1 and 2, or a DLT coefficient file (one column \
                         per camera) for a rig of more cameras"
                    ),
                ));
            }
            let cal = Calibration::read(path)?;
            let rig = StereoRig::new(cal).map_err(|e| {
                DeformError::bad_file(path, "calibration", format!("rectifying the rig: {e}"))
            })?;
            Ok(Rig::OpenCv(Box::new(rig)))
        } else {
            Ok(Rig::Dlt(DltRig::read(path, cameras.indices())?))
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
    pub fn triangulate(&self, l: Pixel, r: Pixel, pc: &PixelCovariance) -> Result<Triangulated> {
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
