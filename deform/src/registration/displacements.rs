//! Landmark displacements in the CT frame: each frame's stereo landmarks registered
//! back to the CT model, and the rigid part of a displacement field separated out.

use super::kabsch::{kabsch, kabsch_weighted};
use super::RigidTransform;
use crate::error::{DeformError, Result};
use nalgebra::Vector3;

/// Landmarks observed in one frame: (observed id, position in the camera frame, metres).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameObservation {
    /// Frame number.
    pub frame: usize,
    /// Observed landmarks.
    pub points: Vec<(String, [f64; 3])>,
}

impl FrameObservation {
    /// Index in `frames` of the frame numbered `frame` (the reference frame of a
    /// registration), or `NotFound`.
    pub fn position_in(frames: &[FrameObservation], frame: usize) -> Result<usize> {
        frames
            .iter()
            .position(|f| f.frame == frame)
            .ok_or_else(|| DeformError::NotFound {
                what: "reference frame",
                key: frame.to_string(),
                among: "the observed frames",
            })
    }
}

/// Displacements of one frame, in the **CT frame** (the frame of the mesh the fit uses).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDisplacement {
    /// Frame number.
    pub frame: usize,
    /// CT landmark index of each displacement (the rows of H), in observation order.
    pub landmarks: Vec<usize>,
    /// `D` (3 per landmark, metres): `T⁻¹(observed) − CT landmark`.
    pub d: Vec<f64>,
    /// Why the frame was skipped (fewer than 3 landmarks), if it was.
    pub skipped: Option<String>,
}

/// Result of [`landmark_displacements`].
#[derive(Clone, Debug, PartialEq)]
pub struct Displacements {
    /// CT → camera transform fitted on the reference frame.
    pub transform: RigidTransform,
    /// The reference (most upright) frame.
    pub reference_frame: usize,
    /// RMS residual of the registration on the reference frame, metres.
    pub reference_rms_m: f64,
    /// One entry per input frame, in input order.
    pub frames: Vec<FrameDisplacement>,
}

/// Landmark displacements per frame (thesis 3.1.3, A.1): register the CT landmarks to
/// the reference (most upright) frame with the given correspondence (observed id → CT
/// landmark index; [`kabsch`]), then for every frame `D = T⁻¹(observed) − CT landmark`
/// for the landmarks seen in it, i.e. the displacement expressed in the CT frame (a
/// covariance Σ of an observed point becomes `Rᵀ Σ R` there).
///
/// Errors: an observed id absent from the correspondence table (naming id and frame),
/// a CT index out of range, a duplicate id in a frame, a reference frame that is missing
/// or has fewer than 3 landmarks. Other frames with fewer than 3 landmarks are returned
/// with `skipped` set and no displacements.
pub fn landmark_displacements(
    ct: &[[f64; 3]],
    frames: &[FrameObservation],
    correspondence: &std::collections::HashMap<String, usize>,
    reference_frame: usize,
) -> Result<Displacements> {
    landmark_displacements_weighted(ct, frames, correspondence, reference_frame, None)
}

/// [`landmark_displacements`] with the registration weighted: `reference_weights` holds
/// one 3×3 weight per observed point of the reference frame (in its `points` order,
/// e.g. the inverse stereo covariances in the camera frame) and the registration is
/// [`kabsch_weighted`] instead of [`kabsch`]; `None` is [`landmark_displacements`].
pub fn landmark_displacements_weighted(
    ct: &[[f64; 3]],
    frames: &[FrameObservation],
    correspondence: &std::collections::HashMap<String, usize>,
    reference_frame: usize,
    reference_weights: Option<&[[[f64; 3]; 3]]>,
) -> Result<Displacements> {
    let mut resolved: Vec<Vec<(usize, [f64; 3])>> = Vec::with_capacity(frames.len());
    for f in frames {
        let mut seen = std::collections::HashSet::new();
        let mut v = Vec::with_capacity(f.points.len());
        for (id, p) in &f.points {
            let in_frame = |e| DeformError::within(format!("frame {}", f.frame), e);
            let &k = correspondence.get(id).ok_or_else(|| {
                in_frame(DeformError::NotFound {
                    what: "observed landmark",
                    key: format!("`{id}`"),
                    among: "the correspondence table",
                })
            })?;
            let at_landmark = |e| in_frame(DeformError::within(format!("landmark `{id}`"), e));
            if k >= ct.len() {
                return Err(at_landmark(DeformError::IndexOutOfBounds {
                    what: "maps to CT landmark",
                    index: k,
                    len: ct.len(),
                }));
            }
            if !seen.insert(k) {
                return Err(at_landmark(DeformError::Degenerate {
                    what: "its CT landmark is observed twice",
                    measured: vec![("CT landmark", k as f64)],
                }));
            }
            if p.iter().any(|x| !x.is_finite()) {
                return Err(at_landmark(DeformError::NotFinite {
                    what: "position",
                    index: None,
                    value: p.to_vec(),
                }));
            }
            v.push((k, *p));
        }
        resolved.push(v);
    }
    let r = FrameObservation::position_in(frames, reference_frame)?;
    if resolved[r].len() < 3 {
        return Err(DeformError::within(
            format!("reference frame {reference_frame}"),
            DeformError::TooFew {
                what: "usable landmarks",
                found: resolved[r].len(),
                needed: 3,
            },
        ));
    }
    let a: Vec<[f64; 3]> = resolved[r].iter().map(|&(k, _)| ct[k]).collect();
    let b: Vec<[f64; 3]> = resolved[r].iter().map(|&(_, p)| p).collect();
    let transform = match reference_weights {
        None => kabsch(&a, &b)?,
        Some(w) => {
            crate::error::check_len(
                "registration weights (one per point)",
                w.len(),
                frames[r].points.len(),
            )
            .map_err(|e| DeformError::within(format!("reference frame {reference_frame}"), e))?;
            kabsch_weighted(&a, &b, w)?
        }
    };
    let reference_rms_m = (a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            let d = (Vector3::from(transform.apply(*x)) - Vector3::from(*y)).norm();
            d * d
        })
        .sum::<f64>()
        / a.len() as f64)
        .sqrt();
    let out = frames
        .iter()
        .zip(&resolved)
        .map(|(f, v)| {
            if v.len() < 3 {
                return FrameDisplacement {
                    frame: f.frame,
                    landmarks: Vec::new(),
                    d: Vec::new(),
                    skipped: Some(format!(
                        "frame {}: {} usable landmarks, at least 3 are needed",
                        f.frame,
                        v.len()
                    )),
                };
            }
            let mut d = Vec::with_capacity(3 * v.len());
            for &(k, p) in v {
                let q = Vector3::from(transform.apply_inverse(p));
                d.extend_from_slice((q - Vector3::from(ct[k])).as_slice());
            }
            FrameDisplacement {
                frame: f.frame,
                landmarks: v.iter().map(|&(k, _)| k).collect(),
                d,
                skipped: None,
            }
        })
        .collect();
    Ok(Displacements {
        transform,
        reference_frame,
        reference_rms_m,
        frames: out,
    })
}

/// Separates the rigid part of landmark displacements: the proper rigid motion
/// `Q(x) = R x + t` that best maps `points` onto `points + d` ([`kabsch`]), and the
/// residual displacements in the moving frame, `Rᵀ(x + d − t) − x`, written over `d`
/// (3 per point). A shape fitted to the residuals as `X + U` is then placed as
/// `Q(X + U)`; distances and rotation-invariant measures are the same in either frame.
/// Errors as [`kabsch`] (fewer than 3 points, collinear points, non-finite input).
pub fn separate_rigid_motion(points: &[[f64; 3]], d: &mut [f64]) -> Result<RigidTransform> {
    crate::error::check_len(
        "rigid motion: displacement values (3 per point)",
        d.len(),
        3 * points.len(),
    )?;
    let moved: Vec<[f64; 3]> = points
        .iter()
        .zip(d.chunks_exact(3))
        .map(|(x, u)| (Vector3::from(*x) + Vector3::new(u[0], u[1], u[2])).into())
        .collect();
    let q = kabsch(points, &moved)?;
    for ((x, y), u) in points.iter().zip(&moved).zip(d.chunks_exact_mut(3)) {
        u.copy_from_slice((Vector3::from(q.apply_inverse(*y)) - Vector3::from(*x)).as_slice());
    }
    Ok(q)
}
