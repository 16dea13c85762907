//! Landmark pixel pairs: CSV with the header `id,xl,yl,xr,yr` (any column order, extra
//! columns ignored), one row per landmark, pixels of the original (distorted) images.

use super::triangulate::{PixelCovariance, StereoRig, TriangulatedPoint};
use crate::error::{DeformError, Result};
use std::path::Path;

/// One landmark seen in both images.
#[derive(Clone, Debug, PartialEq)]
pub struct PixelPair {
    /// Landmark id (as written in the file).
    pub id: String,
    /// Left image pixel `(x, y)`.
    pub left: [f64; 2],
    /// Right image pixel `(x, y)`.
    pub right: [f64; 2],
}

/// Parses pixel pairs from CSV text; `path` only names the source in errors.
pub fn parse_pixel_pairs(text: &str, path: &Path) -> Result<Vec<PixelPair>> {
    Ok(parse_rows(text, path, false)?
        .into_iter()
        .map(|(_, p)| p)
        .collect())
}

/// One row of an observations file: a landmark seen in both images of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePixelPair {
    /// Video frame (instant of the cycle).
    pub frame: usize,
    /// The landmark's pixels in that frame.
    pub pair: PixelPair,
}

/// Parses an observations file, `frame,id,xl,yl,xr,yr` (any column order): an id may
/// appear once per frame. Rows are returned in file order.
pub fn parse_frame_pixel_pairs(text: &str, path: &Path) -> Result<Vec<FramePixelPair>> {
    Ok(parse_rows(text, path, true)?
        .into_iter()
        .map(|(frame, pair)| FramePixelPair { frame, pair })
        .collect())
}

/// Reads an observations file (see [`parse_frame_pixel_pairs`]).
pub fn read_frame_pixel_pairs(path: &Path) -> Result<Vec<FramePixelPair>> {
    let text = crate::limits::read_text(path)?;
    parse_frame_pixel_pairs(&text, path)
}

/// The shared CSV walk: header lookup, numeric checks, unique ids (per frame when the
/// file has a `frame` column, which is then required).
fn parse_rows(text: &str, path: &Path, with_frame: bool) -> Result<Vec<(usize, PixelPair)>> {
    let expected = if with_frame {
        "frame,id,xl,yl,xr,yr"
    } else {
        "id,xl,yl,xr,yr"
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or_else(|| {
        DeformError::bad_file(path, "header", format!("empty file, expected {expected}"))
    })?;
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_lowercase()).collect();
    let col = |name: &str| {
        names.iter().position(|n| n == name).ok_or_else(|| {
            DeformError::bad_file(
                path,
                name,
                format!("missing column `{name}` in header `{header}` (expected {expected})"),
            )
        })
    };
    let cols = [col("id")?, col("xl")?, col("yl")?, col("xr")?, col("yr")?];
    let frame_col = if with_frame {
        Some(col("frame")?)
    } else {
        None
    };
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (lineno, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize, name: &str| {
            fields.get(c).copied().ok_or_else(|| {
                DeformError::bad_file(
                    path,
                    format!("line {}: {name}", lineno + 1),
                    format!("row has {} fields, expected column {}", fields.len(), c + 1),
                )
            })
        };
        let id = get(cols[0], "id")?.to_string();
        let frame = match frame_col {
            None => 0,
            Some(c) => {
                let s = get(c, "frame")?;
                s.parse::<usize>().map_err(|_| {
                    DeformError::bad_file(
                        path,
                        format!("line {}: frame", lineno + 1),
                        format!("`{s}` is not a frame number (a non-negative integer)"),
                    )
                })?
            }
        };
        let mut v = [0.0; 4];
        for (k, name) in ["xl", "yl", "xr", "yr"].iter().enumerate() {
            let s = get(cols[k + 1], name)?;
            let x: f64 = s.parse().map_err(|_| {
                DeformError::bad_file(
                    path,
                    format!("line {}: {name}", lineno + 1),
                    format!("`{s}` is not a number (landmark {id})"),
                )
            })?;
            if !x.is_finite() {
                return Err(DeformError::bad_file(
                    path,
                    format!("line {}: {name}", lineno + 1),
                    format!("pixel coordinate `{s}` of landmark {id} is not finite"),
                ));
            }
            v[k] = x;
        }
        if !seen.insert((frame, id.clone())) {
            let place = if with_frame {
                format!(" in frame {frame}")
            } else {
                String::new()
            };
            return Err(DeformError::bad_file(
                path,
                format!("line {}: id", lineno + 1),
                format!("landmark id `{id}` appears twice{place}"),
            ));
        }
        out.push((
            frame,
            PixelPair {
                id,
                left: [v[0], v[1]],
                right: [v[2], v[3]],
            },
        ));
    }
    Ok(out)
}

/// Reads a pixel-pair CSV file.
pub fn read_pixel_pairs(path: &Path) -> Result<Vec<PixelPair>> {
    let text = crate::limits::read_text(path)?;
    parse_pixel_pairs(&text, path)
}

/// Checks that every pixel lies in the calibration's images; the error names the file,
/// the line's landmark (and frame) and where the pixel is.
pub fn check_pixels_in_image(
    path: &Path,
    calibration: &super::Calibration,
    rows: impl IntoIterator<Item = (Option<usize>, PixelPair)>,
) -> Result<()> {
    for (frame, p) in rows {
        for (view, px) in [("left", p.left), ("right", p.right)] {
            if let Err(problem) = calibration.check_pixel(view, px) {
                let place = frame.map_or(String::new(), |f| format!("frame {f}, "));
                return Err(DeformError::bad_file(
                    path,
                    format!("{place}landmark {}", p.id),
                    format!("{problem} (pixels of the original images expected)"),
                ));
            }
        }
    }
    Ok(())
}

/// Triangulates every pair; an error names the landmark id.
pub fn triangulate_pairs(
    rig: &StereoRig,
    pairs: &[PixelPair],
    pc: &PixelCovariance,
) -> Result<Vec<TriangulatedPoint>> {
    pairs
        .iter()
        .map(|p| {
            rig.triangulate(p.left, p.right, pc)
                .map_err(|e| DeformError::Invalid(format!("landmark {}: {e}", p.id)))
        })
        .collect()
}
