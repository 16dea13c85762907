//! Direction grids read from SOFA files (the positions of a measurement).

use super::hdf5_io::{h5err, open_for_reading, read_f64, read_str_attr};
use super::{Result, SofaError};
use std::path::Path;

/// The directions of a measured grid in a SOFA file, and where they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct SofaGrid {
    /// `[azimuth, elevation]` per position, radians (SOFA convention).
    pub directions_rad: Vec<[f64; 2]>,
    /// The variable read: `SourcePosition`, or `ReceiverPosition` for a
    /// FreeFieldDirectivityTF file (a directivity, such as `pinna beampattern` writes).
    pub variable: &'static str,
    /// The file's `SOFAConventions` attribute ("" if absent).
    pub conventions: String,
}

/// Directions of the positions of a SOFA file, as a grid to evaluate a far field on.
///
/// A receiver measurement (SimpleFreeFieldHRIR/HRTF, GeneralTF, …: loudspeakers around
/// the ear) gives its directions in `SourcePosition` [M or I, 3]; a directivity
/// (FreeFieldDirectivityTF: microphones around the source, pinna's own output) in
/// `ReceiverPosition` [R, 3]. The variable's `Type` attribute must be `spherical`
/// (`Units` "degree, degree, metre": azimuth, elevation in degrees; the radius is
/// ignored) or `cartesian` (`Units` "metre": the direction of the vector); `meter` is
/// accepted for `metre`. Anything else is refused with an error naming the attribute
/// (`SourcePosition:Type`, `SourcePosition:Units`), as are non-finite values, elevations
/// outside ±90° and zero vectors (naming the row). The dataset's size is checked against
/// `budget_bytes` before it is read.
pub fn read_sofa_directions(path: &Path, budget_bytes: u64) -> Result<SofaGrid> {
    let fmt = |field: String, problem: String| SofaError::Format {
        path: path.to_path_buf(),
        field,
        problem,
    };
    let f = open_for_reading(path)?;
    let conventions = read_str_attr(&f, "SOFAConventions").unwrap_or_default();
    let variable = if conventions == "FreeFieldDirectivityTF" {
        "ReceiverPosition"
    } else {
        "SourcePosition"
    };
    let (v, shape) = read_f64(path, &f, variable, budget_bytes)?;
    if shape.len() != 2 || shape[1] != 3 || shape[0] == 0 {
        return Err(fmt(
            variable.into(),
            format!("shape {shape:?}; expected [positions, 3] with at least one position"),
        ));
    }
    let ds = f
        .dataset(variable)
        .map_err(|e| h5err(path, &format!("opening {variable}"), e))?;
    let ty = read_str_attr(&ds, "Type").ok_or_else(|| {
        fmt(
            format!("{variable}:Type"),
            "missing; expected 'spherical' or 'cartesian'".into(),
        )
    })?;
    let units = read_str_attr(&ds, "Units").ok_or_else(|| {
        fmt(
            format!("{variable}:Units"),
            "missing; expected 'degree, degree, metre' (spherical) or 'metre' (cartesian)".into(),
        )
    })?;
    // "degree, degree, metre" / "degree,degree,meter" / "metre" …, case-insensitive
    let unit_words: Vec<String> = units
        .split(',')
        .map(|w| w.trim().to_ascii_lowercase().replace("meter", "metre"))
        .collect();
    let mut directions_rad = Vec::with_capacity(shape[0]);
    match ty.trim().to_ascii_lowercase().as_str() {
        "spherical" => {
            if unit_words.len() != 3 || unit_words[0] != "degree" || unit_words[1] != "degree" {
                return Err(fmt(
                    format!("{variable}:Units"),
                    format!(
                        "is '{units}'; expected 'degree, degree, metre' for spherical positions"
                    ),
                ));
            }
            for (r, c) in v.chunks(3).enumerate() {
                if !(c[0].is_finite() && c[1].is_finite() && c[1].abs() <= 90.0) {
                    return Err(fmt(
                        variable.into(),
                        format!(
                            "row {r} is ({}, {}, {}); expected a finite azimuth and an elevation within ±90 degrees",
                            c[0], c[1], c[2]
                        ),
                    ));
                }
                directions_rad.push([c[0].to_radians(), c[1].to_radians()]);
            }
        }
        "cartesian" => {
            if !unit_words.iter().all(|w| w == "metre") {
                return Err(fmt(
                    format!("{variable}:Units"),
                    format!("is '{units}'; expected 'metre' for cartesian positions"),
                ));
            }
            for (r, c) in v.chunks(3).enumerate() {
                let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                if !(n.is_finite() && n > 0.0) {
                    return Err(fmt(
                        variable.into(),
                        format!(
                            "row {r} is ({}, {}, {}); expected a finite non-zero vector (its direction is used)",
                            c[0], c[1], c[2]
                        ),
                    ));
                }
                directions_rad.push([c[1].atan2(c[0]), (c[2] / n).clamp(-1.0, 1.0).asin()]);
            }
        }
        _ => {
            return Err(fmt(
                format!("{variable}:Type"),
                format!("is '{ty}'; expected 'spherical' or 'cartesian'"),
            ))
        }
    }
    Ok(SofaGrid {
        directions_rad,
        variable,
        conventions,
    })
}
