//! Landmark pixel pairs: CSV with the header `id,xl,yl,xr,yr` (any column order and
//! case, extra columns ignored), one row per landmark, pixels of the original
//! (distorted) images; read with [`pinna_util::csv`].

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

/// A row of a pixel-pair file (columns by header name, any case).
#[derive(serde::Deserialize)]
struct PairRow {
    id: String,
    xl: f64,
    yl: f64,
    xr: f64,
    yr: f64,
}

/// A row of an observations file: a pixel pair and its frame.
#[derive(serde::Deserialize)]
struct FrameRow {
    frame: usize,
    id: String,
    xl: f64,
    yl: f64,
    xr: f64,
    yr: f64,
}

/// A table error as this crate's: the field is the row's line and column.
pub(crate) fn table_error(e: pinna_util::csv::CsvError) -> DeformError {
    let field = match (e.line, &e.column) {
        (Some(l), Some(c)) => format!("line {l}: {c}"),
        (None, Some(c)) => c.clone(),
        (Some(l), None) => format!("line {l}"),
        (None, None) => "header".into(),
    };
    let problem = match e.column.as_deref() {
        // Keep saying what a frame is (the generic text says "whole number").
        Some("frame") if e.line.is_some() && e.problem.contains("whole number") => {
            let value = e.problem.split('`').nth(1).unwrap_or("");
            format!("`{value}` is not a frame number (a non-negative integer)")
        }
        _ => e.problem,
    };
    DeformError::bad_file(e.path, field, problem)
}

/// The shared CSV reading ([`pinna_util::csv`]: header by name in any case, `#` and
/// blank lines skipped), numeric checks, unique ids (per frame when the file has a
/// `frame` column, which is then required).
fn parse_rows(text: &str, path: &Path, with_frame: bool) -> Result<Vec<(usize, PixelPair)>> {
    use pinna_util::csv::{Header, Table};
    let expected = if with_frame {
        "frame,id,xl,yl,xr,yr"
    } else {
        "id,xl,yl,xr,yr"
    };
    let table = Table::parse(path, text, Header::CaseInsensitive, expected).map_err(table_error)?;
    table
        .require(&["id", "xl", "yl", "xr", "yr"], expected)
        .map_err(table_error)?;
    let rows: Vec<(u64, usize, String, [f64; 4])> = if with_frame {
        table.require(&["frame"], expected).map_err(table_error)?;
        table
            .rows::<FrameRow>(&["frame", "id", "xl", "yl", "xr", "yr"])
            .map_err(table_error)?
            .into_iter()
            .map(|r| {
                let v = r.value;
                (r.line, v.frame, v.id, [v.xl, v.yl, v.xr, v.yr])
            })
            .collect()
    } else {
        table
            .rows::<PairRow>(&["id", "xl", "yl", "xr", "yr"])
            .map_err(table_error)?
            .into_iter()
            .map(|r| {
                let v = r.value;
                (r.line, 0, v.id, [v.xl, v.yl, v.xr, v.yr])
            })
            .collect()
    };
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (line, frame, id, v) in rows {
        for (x, name) in v.iter().zip(["xl", "yl", "xr", "yr"]) {
            if !x.is_finite() {
                return Err(DeformError::bad_file(
                    path,
                    format!("line {line}: {name}"),
                    format!("pixel coordinate `{x}` of landmark {id} is not finite"),
                ));
            }
        }
        if !seen.insert((frame, id.clone())) {
            let place = if with_frame {
                format!(" in frame {frame}")
            } else {
                String::new()
            };
            return Err(DeformError::bad_file(
                path,
                format!("line {line}: id"),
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
                .map_err(|e| DeformError::within(format!("landmark {}", p.id), e))
        })
        .collect()
}
