//! The one error type of the `deform` crate.

use std::path::PathBuf;

/// Everything that can go wrong in `deform`. Variants that concern a file carry its
/// path and say which field was wrong and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum DeformError {
    /// An I/O failure on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what was expected.
    #[error("{path}: field `{field}`: {problem}")]
    BadFile {
        path: PathBuf,
        field: String,
        problem: String,
    },
    /// Another library (HDF5, serde_json) failed on a named file. `field` says where,
    /// `problem` what was expected; the library's own error is kept as the source
    /// (error reporters that walk the chain, such as anyhow's `{:#}`, print it after
    /// the message).
    #[error("{path}: field `{field}`: {problem}")]
    Library {
        path: PathBuf,
        field: String,
        problem: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Two inputs whose lengths must agree do not: `found` items of `what` where
    /// `expected` were needed (counts of items, not bytes; `what` says how the two
    /// relate, e.g. "surface stiffness: positions (one per node id)").
    #[error("{what}: {found}, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        found: usize,
        expected: usize,
    },
    /// Too few items of `what` to work with: `found`, at least `needed`.
    #[error("{what}: {found}, at least {needed} needed")]
    TooFew {
        what: &'static str,
        found: usize,
        needed: usize,
    },
    /// An input that must not be empty is (no elements, no nodes, no tissue, ...).
    #[error("{what}")]
    Empty { what: &'static str },
    /// A parameter outside its admissible range. `what` names it with its unit,
    /// `expected` states the range (e.g. "> 0", "in (0, 1)").
    #[error("{what} = {value}, expected {expected}")]
    OutOfRange {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A value that must be finite is NaN or infinite: item `index` of `what` (when
    /// it is one of many), with the offending value as given (in its input unit).
    #[error("{what}{} is not finite: {value:?}", index_suffix(*.index))]
    NotFinite {
        what: &'static str,
        index: Option<usize>,
        value: Vec<f64>,
    },
    /// An index into a collection of `len` items is `index ≥ len`.
    #[error("{what} {index} is out of range (expected < {len})")]
    IndexOutOfBounds {
        what: &'static str,
        index: usize,
        len: usize,
    },
    /// A key (frame number, landmark id, ...) that is not among the known ones.
    #[error("{what} {key} is not among {among}")]
    NotFound {
        what: &'static str,
        key: String,
        among: &'static str,
    },
    /// Input geometry or data for which the quantity is undetermined (collinear
    /// landmarks, parallel rays, singular system, ...), with the measured quantities
    /// that show it (each named with its unit).
    #[error("{what}{}", quantities_suffix(.measured))]
    Degenerate {
        what: &'static str,
        measured: Vec<(&'static str, f64)>,
    },
    /// A search over a parameter (θ, a sweep plane, an iteration) ended without an
    /// answer; `searched` holds the numbers that describe how far it went (each named
    /// with its unit).
    #[error("{what}{}", quantities_suffix(.searched))]
    NoSolution {
        what: &'static str,
        searched: Vec<(&'static str, f64)>,
    },
    /// A grid or buffer whose size would exceed the memory budget (or a hard size
    /// limit): `needed_bytes` against `budget_bytes`, with the sizes that led to it
    /// (each named with its unit).
    #[error(
        "{what}{}: {} against the memory budget of {}",
        quantities_suffix(.measured),
        crate::limits::human_bytes(*.needed_bytes),
        crate::limits::human_bytes(*.budget_bytes)
    )]
    OverBudget {
        what: &'static str,
        needed_bytes: f64,
        budget_bytes: f64,
        measured: Vec<(&'static str, f64)>,
    },
    /// A surface that must be closed has holes (edges used by an odd number of
    /// triangles); the message lists the largest (millimetres).
    #[error("{}", crate::volume_io::triangles::open_surface_message(.holes))]
    OpenSurface {
        holes: Vec<crate::volume_io::triangles::Hole>,
    },
    /// An operation that is not made for this input or mode (the rule, mesh kind or
    /// rig geometry it needs is named in `what`).
    #[error("{what}")]
    Unsupported { what: &'static str },
    /// An error located in one item or source: `context` names it ("element 7",
    /// "landmark `a`", a file path) and `inner` is the error itself (shown in the
    /// message after the context).
    #[error("{context}: {inner}")]
    In {
        context: String,
        inner: Box<DeformError>,
    },
    /// A failure of the elastic fit (degenerate landmarks, bad θ, NaN input, ...).
    #[error(transparent)]
    Fit(#[from] crate::fit::FitError),
}

impl DeformError {
    /// Shorthand for [`DeformError::BadFile`].
    pub fn bad_file(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        DeformError::BadFile {
            path: path.into(),
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// Shorthand for [`DeformError::Library`].
    pub fn library(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        problem: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        DeformError::Library {
            path: path.into(),
            field: field.into(),
            problem: problem.into(),
            source: Box::new(source),
        }
    }

    /// Shorthand for [`DeformError::In`].
    pub fn within(context: impl Into<String>, inner: DeformError) -> Self {
        DeformError::In {
            context: context.into(),
            inner: Box::new(inner),
        }
    }

    /// The error itself, through any [`DeformError::In`] contexts.
    pub fn innermost(&self) -> &DeformError {
        match self {
            DeformError::In { inner, .. } => inner.innermost(),
            other => other,
        }
    }

    /// Shorthand for [`DeformError::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DeformError::Io {
            path: path.into(),
            source,
        }
    }
}

/// A failed atomic write (making the temporary file, renaming it onto the target) is
/// an I/O failure on the target.
impl From<pinna_util::AtomicWriteError> for DeformError {
    fn from(e: pinna_util::AtomicWriteError) -> Self {
        DeformError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

/// A [`DeformError::LengthMismatch`] unless `found == expected`.
pub(crate) fn check_len(what: &'static str, found: usize, expected: usize) -> Result<()> {
    if found != expected {
        return Err(DeformError::LengthMismatch {
            what,
            found,
            expected,
        });
    }
    Ok(())
}

/// A [`DeformError::IndexOutOfBounds`] for the first of `indices` that is `≥ len`
/// (`what` names them).
pub(crate) fn check_indices(what: &'static str, indices: &[usize], len: usize) -> Result<()> {
    if let Some(&index) = indices.iter().find(|&&i| i >= len) {
        return Err(DeformError::IndexOutOfBounds { what, index, len });
    }
    Ok(())
}

/// Checks that `indices` are strictly increasing and below `len` (`what` names them).
pub(crate) fn check_strictly_increasing(
    what: &'static str,
    indices: &[usize],
    len: usize,
) -> Result<()> {
    check_indices(what, indices, len)?;
    if let Some(w) = indices.windows(2).find(|w| w[0] >= w[1]) {
        return Err(DeformError::Degenerate {
            what: "indices must be strictly increasing",
            measured: vec![("index", w[0] as f64), ("next index", w[1] as f64)],
        });
    }
    Ok(())
}

/// Checks that every element of `elements` refers to nodes below `node_count`; the
/// error names the element ("{context}: element 7") and the node.
pub(crate) fn check_element_nodes(
    context: &str,
    elements: &[[usize; 8]],
    node_count: usize,
) -> Result<()> {
    for (ei, e) in elements.iter().enumerate() {
        if let Some(&p) = e.iter().find(|&&p| p >= node_count) {
            return Err(DeformError::within(
                format!("{context}: element {ei}"),
                DeformError::IndexOutOfBounds {
                    what: "node",
                    index: p,
                    len: node_count,
                },
            ));
        }
    }
    Ok(())
}

/// " 7" for an index, "" for none.
fn index_suffix(index: Option<usize>) -> String {
    index.map(|i| format!(" {i}")).unwrap_or_default()
}

/// " (a = 1, b = 2)" for named quantities, "" for none.
fn quantities_suffix(q: &[(&'static str, f64)]) -> String {
    if q.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = q.iter().map(|(n, v)| format!("{n} = {v}")).collect();
    format!(" ({})", parts.join(", "))
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, DeformError>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elasticity::Material;
    use crate::registration::{hungarian, kabsch, kabsch_weighted};
    use crate::volume::Volume;

    const SQUARE: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.5],
    ];

    #[test]
    fn length_mismatch_carries_both_lengths() {
        let w = [[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]; 3];
        let e = kabsch_weighted(&SQUARE, &SQUARE, &w).unwrap_err();
        assert!(
            matches!(
                e,
                DeformError::LengthMismatch {
                    found: 3,
                    expected: 4,
                    ..
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "weighted rigid registration: weights (one per point): 3, expected 4"
        );
    }

    #[test]
    fn too_few_and_not_finite_carry_the_count_and_the_point() {
        let e = kabsch(&SQUARE[..2], &SQUARE[..2]).unwrap_err();
        assert!(
            matches!(
                e,
                DeformError::TooFew {
                    found: 2,
                    needed: 3,
                    ..
                }
            ),
            "{e:?}"
        );
        let mut bad = SQUARE;
        bad[2][1] = f64::NAN;
        match kabsch(&SQUARE, &bad).unwrap_err() {
            DeformError::NotFinite {
                index: Some(2),
                value,
                ..
            } => assert!(value[0] == 0.0 && value[1].is_nan()),
            e => panic!("{e:?}"),
        }
        let e = hungarian(&[1.0, f64::INFINITY, 2.0, 3.0], 2, 2).unwrap_err();
        assert!(
            matches!(e, DeformError::NotFinite { index: Some(1), .. }),
            "{e:?}"
        );
    }

    #[test]
    fn out_of_range_carries_the_value() {
        let m = Material {
            youngs_modulus: 1.0,
            poisson_ratio: 0.5,
        };
        match m.lame().unwrap_err() {
            DeformError::OutOfRange { what, value, .. } => {
                assert_eq!(value, 0.5);
                assert!(what.contains("Poisson"));
            }
            e => panic!("{e:?}"),
        }
        let e = Volume::new([2, 2, 2], -1e-4, [0.0; 3]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "voxel size (m) = -0.0001, expected positive and finite"
        );
    }

    #[test]
    fn contexts_keep_the_typed_error_inside() {
        let v = Volume::new([2, 2, 2], 1e-4, [0.0; 3]).unwrap();
        let e = v.validate("ear.h5").unwrap_err();
        assert!(
            matches!(e, DeformError::In { ref context, .. } if context == "ear.h5"),
            "{e:?}"
        );
        assert!(
            matches!(
                e.innermost(),
                DeformError::TooFew {
                    found: 0,
                    needed: 1,
                    ..
                }
            ),
            "{e:?}"
        );
        let e = check_element_nodes(
            "mesh",
            &[[0, 1, 2, 3, 4, 5, 6, 7], [0, 1, 2, 3, 4, 5, 6, 9]],
            8,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "mesh: element 1: node 9 is out of range (expected < 8)"
        );
        assert!(matches!(
            e.innermost(),
            DeformError::IndexOutOfBounds {
                index: 9,
                len: 8,
                ..
            }
        ));
    }

    #[test]
    fn library_errors_keep_their_source() {
        let dir = std::env::temp_dir().join(format!("deform-error-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("cal.json");
        std::fs::write(&p, "{\"image_size\": [640, 480]}").unwrap();
        let e = crate::stereo::Calibration::read(&p).unwrap_err();
        assert!(
            matches!(e, DeformError::Library { ref field, .. } if field == "calibration"),
            "{e:?}"
        );
        let source = std::error::Error::source(&e).expect("the JSON error is the source");
        assert!(source.downcast_ref::<serde_json::Error>().is_some());
        assert!(source.to_string().contains("missing field"), "{source}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn quantities_are_named_in_the_message() {
        let e = DeformError::Degenerate {
            what: "collinear",
            measured: vec![("a (m)", 1.5), ("b", 2.0)],
        };
        assert_eq!(e.to_string(), "collinear (a (m) = 1.5, b = 2)");
        let e = DeformError::NotFinite {
            what: "point",
            index: None,
            value: vec![f64::NAN],
        };
        assert_eq!(e.to_string(), "point is not finite: [NaN]");
    }
}
