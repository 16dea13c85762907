//! Which shapes enter the two-sample KS test of mainlobe vs sidelobe mean beam overlaps
//! (thesis 6.1–6.2), and the test on them.
//!
//! The thesis (6.1): "In order to compare the changes in main- and sidelobes with
//! frequency, only beampatterns with strong sidelobes were selected. The strength of the
//! sidelobes was determined by looking at their total sensitivity. Strong sidelobes were
//! defined as having an average total sensitivity across frequency three times greater
//! than that of the mainlobe." and (6.2) "the sidelobe locations overlapped much less
//! across frequency than those of the mainlobes (Fig. 6.7, p < 0.1%, two-sample
//! Kolmogorov-Smirnov test)".
//!
//! So by default ([`KsSelection::StrongSidelobes`]) both samples come from the same
//! shapes, those with strong sidelobes ([`crate::lobe::LobeAnalysis::strong_sidelobes`]),
//! one mainlobe and one sidelobe mean overlap each: equal sizes.
//! [`KsSelection::WithSidelobe`] takes every shape whose dominant-sidelobe mean overlap is
//! defined, again both samples from the same shapes. In both, a shape whose sidelobe
//! overlap is undefined (two adjacent frequencies without a dominant sidelobe) is left
//! out of both samples and counted. With fewer than [`KS_MIN_SHAPES`] shapes there is no
//! test, and the reason says so.

use crate::error::Result;
use crate::ks::{ks_2samp, KsMethod, KsResult};
use serde::Serialize;

/// Fewest shapes per sample the KS test is run on: with one value per sample the
/// statistic is 0 or 1 and the p-value 1 whatever the data.
pub const KS_MIN_SHAPES: usize = 2;

/// Which shapes enter the KS test.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KsSelection {
    /// The thesis: only shapes with strong sidelobes (mean T_SL ≥ ratio · mean T_ML).
    #[default]
    StrongSidelobes,
    /// Every shape with a defined dominant-sidelobe mean overlap.
    WithSidelobe,
}

impl KsSelection {
    /// The setting's name, as parsed and serialised.
    pub fn name(self) -> &'static str {
        match self {
            KsSelection::StrongSidelobes => "strong_sidelobes",
            KsSelection::WithSidelobe => "with_sidelobe",
        }
    }

    /// The shapes it takes, in words ("shapes with strong sidelobes").
    pub fn describe(self) -> &'static str {
        match self {
            KsSelection::StrongSidelobes => "shapes with strong sidelobes",
            KsSelection::WithSidelobe => "shapes with a sidelobe",
        }
    }

    /// Why `shape` is left out of both samples, or `None` when it enters them: a shape
    /// without strong sidelobes is [`Exclusion::NotStrong`] under
    /// [`KsSelection::StrongSidelobes`] (whatever its sidelobe), otherwise one whose
    /// sidelobe mean overlap is undefined (`None` or NaN) is [`Exclusion::NoSidelobe`].
    pub fn excludes(self, shape: &ShapeOverlaps) -> Option<Exclusion> {
        if self == KsSelection::StrongSidelobes && !shape.strong_sidelobes {
            Some(Exclusion::NotStrong)
        } else if !shape.sidelobe.is_some_and(f64::is_finite) {
            Some(Exclusion::NoSidelobe)
        } else {
            None
        }
    }

    /// What a taken shape has ("strong sidelobes and a defined sidelobe overlap").
    fn criterion(self) -> &'static str {
        match self {
            KsSelection::StrongSidelobes => "strong sidelobes and a defined sidelobe overlap",
            KsSelection::WithSidelobe => "a defined sidelobe overlap",
        }
    }
}

impl std::str::FromStr for KsSelection {
    type Err = crate::LobesError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "strong_sidelobes" => Ok(KsSelection::StrongSidelobes),
            "with_sidelobe" => Ok(KsSelection::WithSidelobe),
            _ => Err(crate::LobesError::InvalidChoice {
                name: "KS sample".into(),
                value: s.into(),
                expected: "\"strong_sidelobes\" (the thesis: only shapes with strong sidelobes) or \"with_sidelobe\" (every shape with a sidelobe)".into(),
            }),
        }
    }
}

impl std::fmt::Display for KsSelection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a shape is in neither sample ([`KsSelection::excludes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Exclusion {
    /// The selection takes only shapes with strong sidelobes, and this one's are not.
    NotStrong,
    /// Its dominant-sidelobe mean overlap is undefined (two adjacent frequencies
    /// without a dominant sidelobe).
    NoSidelobe,
}

impl Exclusion {
    /// The reason in words.
    pub fn describe(self) -> &'static str {
        match self {
            Exclusion::NotStrong => "no strong sidelobes",
            Exclusion::NoSidelobe => {
                "sidelobe overlap undefined (two adjacent frequencies without a dominant sidelobe)"
            }
        }
    }
}

/// What the selection needs of one shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeOverlaps {
    /// Mean adjacent-frequency overlap of the mainlobe.
    pub mainlobe: f64,
    /// The same of the dominant sidelobe; `None` (or NaN) where undefined.
    pub sidelobe: Option<f64>,
    /// [`crate::lobe::LobeAnalysis::strong_sidelobes`].
    pub strong_sidelobes: bool,
}

/// The two samples of the KS test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KsSamples {
    pub selection: KsSelection,
    /// Number of shapes it chose from.
    pub candidates: usize,
    /// Indices (into the input) of the shapes in both samples, in input order.
    pub shapes: Vec<usize>,
    /// Their mainlobe mean overlaps.
    pub mainlobe: Vec<f64>,
    /// Their sidelobe mean overlaps.
    pub sidelobe: Vec<f64>,
    /// Shapes the selection would take but whose sidelobe overlap is undefined.
    pub undefined_sidelobe: Vec<usize>,
}

/// Picks the shapes of the KS test (module doc).
pub fn select(shapes: &[ShapeOverlaps], selection: KsSelection) -> KsSamples {
    let mut out = KsSamples {
        selection,
        candidates: shapes.len(),
        shapes: Vec::new(),
        mainlobe: Vec::new(),
        sidelobe: Vec::new(),
        undefined_sidelobe: Vec::new(),
    };
    for (i, s) in shapes.iter().enumerate() {
        match (selection.excludes(s), s.sidelobe) {
            (None, Some(sl)) => {
                out.shapes.push(i);
                out.mainlobe.push(s.mainlobe);
                out.sidelobe.push(sl);
            }
            // every shape "has" a mainlobe; only those with a sidelobe count as lacking one
            (Some(Exclusion::NoSidelobe), _) if selection == KsSelection::StrongSidelobes => {
                out.undefined_sidelobe.push(i)
            }
            _ => {}
        }
    }
    out
}

/// The KS test on the selected shapes, or why there is none.
#[derive(Clone, Debug, PartialEq)]
pub enum KsOutcome {
    Tested(KsResult),
    NotTested { reason: String },
}

impl KsSamples {
    /// Two-sided two-sample KS of the mainlobe vs the sidelobe sample ([`KsMethod::Auto`]),
    /// or [`KsOutcome::NotTested`] with fewer than [`KS_MIN_SHAPES`] shapes.
    pub fn test(&self) -> Result<KsOutcome> {
        let n = self.shapes.len();
        if n < KS_MIN_SHAPES {
            return Ok(KsOutcome::NotTested {
                reason: format!(
                    "{n} of {} shapes {} {}; the KS test needs at least {KS_MIN_SHAPES}",
                    self.candidates,
                    if n == 1 { "has" } else { "have" },
                    self.selection.criterion(),
                ),
            });
        }
        Ok(KsOutcome::Tested(ks_2samp(
            &self.mainlobe,
            &self.sidelobe,
            KsMethod::Auto,
        )?))
    }
}

/// One group's (e.g. one individual's) mean overlaps against those of all other groups,
/// for the mainlobe and the dominant sidelobe: [`against_rest`].
#[derive(Clone, Debug, PartialEq)]
pub struct GroupVsRest {
    /// The group's index.
    pub group: usize,
    /// Its shapes in the KS sample.
    pub shapes: usize,
    /// The other groups' shapes in the KS sample.
    pub rest_shapes: usize,
    /// KS of the group's mainlobe mean overlaps against the rest's.
    pub mainlobe: KsOutcome,
    /// KS of the group's sidelobe mean overlaps against the rest's.
    pub sidelobe: KsOutcome,
    /// Bonferroni-adjusted p-values, min(1, k · p) with k the number of groups tested
    /// for that lobe (`None` where not tested).
    pub mainlobe_pvalue_bonferroni: Option<f64>,
    pub sidelobe_pvalue_bonferroni: Option<f64>,
}

/// The between-group comparison: for every group `g` in `0..groups`, the two-sided
/// two-sample KS test ([`KsMethod::Auto`]) of the mean overlaps of `g`'s shapes in
/// `samples` against those of every other group's shapes in `samples`, separately for
/// the mainlobe and the sidelobe. `group_of[i]` is the group of input shape `i` (the
/// indices of [`KsSamples::shapes`]). Both sides need at least [`KS_MIN_SHAPES`] shapes;
/// otherwise that group is not tested and the reason says why. The Bonferroni
/// adjustment counts the groups tested (the same for both lobes, whose samples come
/// from the same shapes).
pub fn against_rest(
    samples: &KsSamples,
    group_of: &[usize],
    groups: usize,
) -> Result<Vec<GroupVsRest>> {
    if let Some(&i) = samples.shapes.iter().find(|&&i| i >= group_of.len()) {
        return Err(crate::LobesError::BadSample {
            sample: "groups".into(),
            problem: format!(
                "shape {i} has no group ({} group labels); expected one per shape",
                group_of.len()
            ),
        });
    }
    let mut out = Vec::with_capacity(groups);
    for g in 0..groups {
        let (mut ml_in, mut ml_rest, mut sl_in, mut sl_rest) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (k, &i) in samples.shapes.iter().enumerate() {
            if group_of[i] == g {
                ml_in.push(samples.mainlobe[k]);
                sl_in.push(samples.sidelobe[k]);
            } else {
                ml_rest.push(samples.mainlobe[k]);
                sl_rest.push(samples.sidelobe[k]);
            }
        }
        let (n, m) = (ml_in.len(), ml_rest.len());
        let (mainlobe, sidelobe) = if n < KS_MIN_SHAPES || m < KS_MIN_SHAPES {
            let reason = format!(
                "{n} of the group's shapes and {m} of the others' are in the KS sample ({}); \
                 the KS test needs at least {KS_MIN_SHAPES} on each side",
                samples.selection.describe()
            );
            (
                KsOutcome::NotTested {
                    reason: reason.clone(),
                },
                KsOutcome::NotTested { reason },
            )
        } else {
            (
                KsOutcome::Tested(ks_2samp(&ml_in, &ml_rest, KsMethod::Auto)?),
                KsOutcome::Tested(ks_2samp(&sl_in, &sl_rest, KsMethod::Auto)?),
            )
        };
        out.push(GroupVsRest {
            group: g,
            shapes: n,
            rest_shapes: m,
            mainlobe,
            sidelobe,
            mainlobe_pvalue_bonferroni: None,
            sidelobe_pvalue_bonferroni: None,
        });
    }
    let tested = out
        .iter()
        .filter(|c| matches!(c.mainlobe, KsOutcome::Tested(_)))
        .count();
    for c in &mut out {
        let adjust = |o: &KsOutcome| match o {
            KsOutcome::Tested(k) => Some(crate::stats::bonferroni(k.pvalue, tested)),
            KsOutcome::NotTested { .. } => None,
        };
        c.mainlobe_pvalue_bonferroni = adjust(&c.mainlobe);
        c.sidelobe_pvalue_bonferroni = adjust(&c.sidelobe);
    }
    Ok(out)
}
