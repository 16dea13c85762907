//! Mainlobe, sidelobes and the dominant sidelobe of a beampattern (thesis 6.1), and the
//! measures taken from them.
//!
//! Per frequency f, with linear gain g(x̂) ≥ 0 (amplitude, so that dB = 20 log₁₀):
//!
//! * normalised gain D = g / max g (0 dB at the global maximum x̂₀);
//! * **mainlobe** ML = the connected component of {D ≥ 10^(−3/20)} that contains x̂₀;
//! * **sidelobe region** SL = {x̂ ∉ ML : D ≥ 10^(floor/20)}, floor = −15 dB by default;
//! * **dominant sidelobe**: among the local maxima of D in SL (cells whose gain is ≥ that
//!   of every neighbour), the largest, D_s at x̂_s; the sidelobe is represented by the
//!   connected component of {x̂ ∉ ML : D ≥ D_s · 10^(−3/20)} that contains x̂_s ("its own
//!   −3 dB region about that maximum");
//! * **contour-refined solid angle** of a lobe: cells are in or out of a region by their
//!   centre value, which moves a contour by up to half a cell (notably for lobes concentric
//!   with the grid's rows, e.g. on a pole). The refined value keeps interior cells whole
//!   and, for the cells on either side of the region's boundary, counts the share of
//!   k × k sub-cells (k = 8) whose interpolated gain ([`SphericalGrid::interpolate`]) is at
//!   or above the contour level;
//! * **total sensitivity** (eq. 6.1, with the correct weight dΩ = cos ϑ dϑ dφ):
//!   T_R = ∫_R D dΩ ≈ Σ_{i∈R} Dᵢ ΔΩᵢ, for R = ML and R = SL, where the directivity D is
//!   the normalised amplitude g / max g ([`Directivity::Amplitude`], default) or the
//!   normalised power (g / max g)² ([`Directivity::Power`]); the thesis writes only
//!   "D(θ, φ, f)" and does not say which ([`Directivity`]). The regions do not depend on
//!   the choice (their contours are levels in dB, the same in amplitude and power);
//! * **strong sidelobes** (thesis 6.1: "an average total sensitivity across frequency
//!   three times greater than that of the mainlobe"): mean_f T_SL ≥ 3 · mean_f T_ML
//!   (ratio configurable). The ratio is a ratio of the T of the chosen directivity, so
//!   3 in power is not 3 in amplitude: T_power / T_amplitude of a region is the
//!   D-weighted mean amplitude over it, ≥ 1/√2 on the mainlobe and < 1/√2 on every
//!   sidelobe cell below −3 dB, so in power the sidelobes weigh less against the
//!   mainlobe and fewer shapes pass the same ratio (a sidelobe region all at −15 dB,
//!   amplitude 0.18, against a mainlobe of weighted mean amplitude 0.85 passes power
//!   ratio 3 only at amplitude ratio 3 · 0.85 / 0.18 ≈ 14);
//! * **beam overlap** between the same lobe at adjacent frequencies:
//!   O = |A ∩ B| / |A ∪ B| in solid angle, and its mean over the adjacent pairs
//!   (4 pairs for 60:5:80 kHz).

use crate::error::{LobesError, Result};
use crate::grid::{Direction, SphericalGrid};
use crate::region::{check_len, component_containing, overlap, Region};
use serde::Serialize;

/// What the directivity D(θ, φ, f) of the total sensitivity (thesis eq. 6.1) is.
///
/// The thesis: "The total sensitivities of the main- and sidelobes were calculated as
/// T_mainlobe = ∫_ML D(θ, φ, f) sin φ dφ dθ, T_sidelobe = ∫_SL D(θ, φ, f) sin φ dφ dθ"
/// (eq. 6.1), the beampattern being "the distribution of receiver sensitivity over
/// direction" (ch. 1) and its levels "beam gain" in dB. Whether D is the amplitude |p|
/// or the power |p|² is not said; both are offered, normalised to 1 at the global
/// maximum of each frequency.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Directivity {
    /// D = |p| / max |p| (the gain as this crate takes it; dB = 20 log₁₀ D). Default:
    /// the behaviour before the setting existed, and the quantity whose dB contours
    /// (−3 dB, −15 dB) define the regions.
    #[default]
    Amplitude,
    /// D = (|p| / max |p|)² (dB = 10 log₁₀ D).
    Power,
}

impl Directivity {
    /// The setting's name, as parsed and serialised (`amplitude`, `power`).
    pub fn name(self) -> &'static str {
        match self {
            Directivity::Amplitude => "amplitude",
            Directivity::Power => "power",
        }
    }

    /// D of a normalised amplitude `a` = |p| / max |p|.
    pub fn of_amplitude(self, a: f64) -> f64 {
        match self {
            Directivity::Amplitude => a,
            Directivity::Power => a * a,
        }
    }
}

impl std::str::FromStr for Directivity {
    type Err = LobesError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "amplitude" => Ok(Directivity::Amplitude),
            "power" => Ok(Directivity::Power),
            _ => Err(LobesError::InvalidChoice {
                name: "directivity".into(),
                value: s.into(),
                expected: "\"amplitude\" (D = |p|) or \"power\" (D = |p|²)".into(),
            }),
        }
    }
}

impl std::fmt::Display for Directivity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Thresholds of the lobe definitions, in dB relative to the relevant maximum, and the
/// directivity of the total sensitivity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LobeParams {
    /// Mainlobe contour below the global maximum, dB (default 3).
    pub mainlobe_drop_db: f64,
    /// Floor of the sidelobe region, dB below the global maximum (default 15).
    pub sidelobe_floor_db: f64,
    /// Contour of the dominant sidelobe below its own maximum, dB (default 3).
    pub sidelobe_drop_db: f64,
    /// Strong-sidelobe ratio of mean sensitivities (default 3, thesis 6.1: "three times
    /// greater"); a ratio of T in the chosen [`Directivity`].
    pub strong_ratio: f64,
    /// D of the total sensitivity (eq. 6.1): amplitude (default) or power.
    pub directivity: Directivity,
}

impl Default for LobeParams {
    fn default() -> Self {
        Self {
            mainlobe_drop_db: 3.0,
            sidelobe_floor_db: 15.0,
            sidelobe_drop_db: 3.0,
            strong_ratio: 3.0,
            directivity: Directivity::Amplitude,
        }
    }
}

impl LobeParams {
    /// Checks every threshold is a finite positive number (the error names the field).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("mainlobe_drop_db", self.mainlobe_drop_db),
            ("sidelobe_floor_db", self.sidelobe_floor_db),
            ("sidelobe_drop_db", self.sidelobe_drop_db),
            ("strong_ratio", self.strong_ratio),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LobesError::InvalidParameter {
                    name: name.into(),
                    value: v,
                    expected: "a finite positive number".into(),
                });
            }
        }
        Ok(())
    }
}

/// The lobes of one frequency.
#[derive(Clone, Debug, PartialEq)]
pub struct FrequencyLobes {
    /// Cell of the global maximum.
    pub peak_cell: usize,
    /// Maximum linear gain (the normalisation).
    pub peak_gain: f64,
    /// Mainlobe region.
    pub mainlobe: Region,
    /// Sidelobe region (everything outside the mainlobe above the floor).
    pub sidelobes: Region,
    /// Dominant sidelobe: (cell of its maximum, its normalised gain, its −3 dB region).
    pub dominant: Option<DominantSidelobe>,
    /// T_ML = Σ_{ML} D ΔΩ, sr.
    pub mainlobe_sensitivity: f64,
    /// T_SL = Σ_{SL} D ΔΩ, sr.
    pub sidelobe_sensitivity: f64,
    /// |ML|, sr (sum of the mainlobe cells' solid angles).
    pub mainlobe_solid_angle: f64,
    /// |ML| with the contour resolved inside the boundary cells, sr (module doc).
    pub mainlobe_solid_angle_refined: f64,
    /// |SL|, sr.
    pub sidelobe_solid_angle: f64,
}

/// The dominant sidelobe of one frequency.
#[derive(Clone, Debug, PartialEq)]
pub struct DominantSidelobe {
    /// Cell of its maximum.
    pub peak_cell: usize,
    /// Its maximum, normalised to the global maximum (linear).
    pub peak_gain: f64,
    /// Its own −3 dB region.
    pub region: Region,
    /// Solid angle of that region, sr.
    pub solid_angle: f64,
    /// The same with the contour resolved inside the boundary cells, sr.
    pub solid_angle_refined: f64,
}

/// Sub-cells per side used by [`refined_solid_angle`].
pub const REFINE_SUBCELLS: usize = 8;

/// Solid angle of `region` (cells with gain ≥ `level`) with its contour resolved inside the
/// boundary cells (module doc). `excluded` cells (e.g. the mainlobe, for a sidelobe)
/// never count.
pub fn refined_solid_angle(
    grid: &dyn SphericalGrid,
    solid_angles: &[f64],
    gains: &[f64],
    region: &Region,
    level: f64,
    excluded: Option<&[bool]>,
) -> f64 {
    let mut inside = vec![false; gains.len()];
    for &i in region.cells() {
        inside[i] = true;
    }
    let mut nb = Vec::with_capacity(8);
    let mut pts = Vec::with_capacity(REFINE_SUBCELLS * REFINE_SUBCELLS);
    let mut outside_done = vec![false; gains.len()];
    let fraction_above = |i: usize, pts: &mut Vec<(Direction, f64)>| -> f64 {
        grid.subcell_points(i, REFINE_SUBCELLS, pts);
        pts.iter()
            .filter(|(d, _)| grid.interpolate(gains, *d) >= level)
            .map(|(_, w)| w)
            .sum::<f64>()
    };
    let mut total = 0.0;
    for &i in region.cells() {
        grid.neighbours(i, &mut nb);
        let boundary = nb.iter().any(|&j| !inside[j]);
        if !boundary {
            total += solid_angles[i];
            continue;
        }
        total += fraction_above(i, &mut pts);
        for &j in nb.iter() {
            if inside[j] || outside_done[j] || excluded.is_some_and(|e| e[j]) {
                continue;
            }
            outside_done[j] = true;
            total += fraction_above(j, &mut pts);
        }
    }
    total
}

/// Checks gains: right length, finite, non-negative.
pub fn validate_gains(grid: &dyn SphericalGrid, gains: &[f64], frequency: usize) -> Result<()> {
    check_len(
        grid,
        gains.len(),
        &format!("gains at frequency index {frequency}"),
    )?;
    if let Some((i, &v)) = gains
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(LobesError::InvalidGain {
            frequency,
            direction: i,
            value: v,
        });
    }
    Ok(())
}

/// Lobes of one frequency's linear gains on `grid` (see the module doc).
pub fn find_lobes(
    grid: &dyn SphericalGrid,
    solid_angles: &[f64],
    gains: &[f64],
    params: &LobeParams,
    frequency: usize,
) -> Result<FrequencyLobes> {
    params.validate()?;
    validate_gains(grid, gains, frequency)?;
    check_len(grid, solid_angles.len(), "solid angles")?;
    let (peak_cell, peak_gain) =
        gains
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |acc, (i, v)| if v > acc.1 { (i, v) } else { acc },
            );
    if peak_gain <= 0.0 {
        return Err(LobesError::ZeroPattern { frequency });
    }
    let inv = 1.0 / peak_gain;
    let t_main = db_to_lin(-params.mainlobe_drop_db);
    let t_floor = db_to_lin(-params.sidelobe_floor_db);
    let mask: Vec<bool> = gains.iter().map(|&g| g * inv >= t_main).collect();
    let mainlobe = component_containing(grid, &mask, peak_cell)?;
    let mut in_main = vec![false; gains.len()];
    for &i in mainlobe.cells() {
        in_main[i] = true;
    }
    let side_mask: Vec<bool> = gains
        .iter()
        .zip(&in_main)
        .map(|(&g, &m)| !m && g * inv >= t_floor)
        .collect();
    let sidelobes = Region::from_mask(&side_mask);

    // Largest local maximum inside the sidelobe region.
    let mut nb = Vec::with_capacity(8);
    let mut best: Option<(usize, f64)> = None;
    for &i in sidelobes.cells() {
        let g = gains[i];
        if best.is_some_and(|(_, b)| g <= b) {
            continue;
        }
        grid.neighbours(i, &mut nb);
        if nb.iter().all(|&j| gains[j] <= g) {
            best = Some((i, g));
        }
    }
    let dominant = match best {
        None => None,
        Some((cell, g)) => {
            let t = g * db_to_lin(-params.sidelobe_drop_db);
            let m: Vec<bool> = gains
                .iter()
                .zip(&in_main)
                .map(|(&v, &mm)| !mm && v >= t)
                .collect();
            let region = component_containing(grid, &m, cell)?;
            let solid_angle = region.solid_angle(solid_angles);
            let solid_angle_refined =
                refined_solid_angle(grid, solid_angles, gains, &region, t, Some(&in_main));
            Some(DominantSidelobe {
                peak_cell: cell,
                peak_gain: g * inv,
                region,
                solid_angle,
                solid_angle_refined,
            })
        }
    };
    let dir = params.directivity;
    let sens = |r: &Region| -> f64 {
        r.cells()
            .iter()
            .map(|&i| dir.of_amplitude(gains[i] * inv) * solid_angles[i])
            .sum()
    };
    Ok(FrequencyLobes {
        peak_cell,
        peak_gain,
        mainlobe_sensitivity: sens(&mainlobe),
        sidelobe_sensitivity: sens(&sidelobes),
        mainlobe_solid_angle: mainlobe.solid_angle(solid_angles),
        mainlobe_solid_angle_refined: refined_solid_angle(
            grid,
            solid_angles,
            gains,
            &mainlobe,
            peak_gain * t_main,
            None,
        ),
        sidelobe_solid_angle: sidelobes.solid_angle(solid_angles),
        mainlobe,
        sidelobes,
        dominant,
    })
}

/// Total sensitivity ∫_R D dΩ ≈ Σ_{i∈R} Dᵢ ΔΩᵢ (thesis eq. 6.1) of region `r` for linear
/// amplitude gains `gains` normalised by `norm` (pass the pattern's maximum), with
/// D = gain / norm ([`Directivity::Amplitude`]) or (gain / norm)² ([`Directivity::Power`]).
pub fn total_sensitivity(
    r: &Region,
    gains: &[f64],
    norm: f64,
    solid_angles: &[f64],
    directivity: Directivity,
) -> Result<f64> {
    if r.is_empty() {
        return Err(LobesError::EmptyRegion {
            what: "region of the total sensitivity".into(),
        });
    }
    Ok(r.cells()
        .iter()
        .map(|&i| directivity.of_amplitude(gains[i] / norm) * solid_angles[i])
        .sum())
}

/// dB → linear amplitude ratio, 10^(dB/20).
pub fn db_to_lin(db: f64) -> f64 {
    10f64.powf(db / 20.0)
}

/// Overlaps of consecutive regions (frequency f with f+1) and their mean.
/// Needs at least two regions; an empty union is an error.
pub fn adjacent_overlaps(
    regions: &[&Region],
    solid_angles: &[f64],
    what: &str,
) -> Result<(Vec<f64>, f64)> {
    if regions.len() < 2 {
        return Err(LobesError::TooFewFrequencies {
            what: format!("beam overlap of the {what}"),
            needed: 2,
            got: regions.len(),
        });
    }
    let v = regions
        .windows(2)
        .map(|w| overlap(w[0], w[1], solid_angles))
        .collect::<Result<Vec<_>>>()?;
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    Ok((v, mean))
}

/// A beampattern's lobes over all its frequencies and the measures across frequency.
#[derive(Clone, Debug)]
pub struct LobeAnalysis {
    /// Per frequency.
    pub per_frequency: Vec<FrequencyLobes>,
    /// Mean over frequency of T_ML.
    pub mean_mainlobe_sensitivity: f64,
    /// Mean over frequency of T_SL.
    pub mean_sidelobe_sensitivity: f64,
    /// mean T_SL ≥ ratio · mean T_ML (thesis 6.1, "strong sidelobes").
    pub strong_sidelobes: bool,
}

/// Lobes of every frequency of a frequency-major gain array (`gains[f * n + i]`).
pub fn analyse(
    grid: &dyn SphericalGrid,
    gains: &[f64],
    n_frequencies: usize,
    params: &LobeParams,
) -> Result<LobeAnalysis> {
    let n = grid.len();
    if n_frequencies == 0 || gains.len() != n * n_frequencies {
        return Err(LobesError::GridMismatch {
            what: format!("gains of {n_frequencies} frequencies"),
            expected: n * n_frequencies.max(1),
            got: gains.len(),
        });
    }
    let w = grid.solid_angles();
    let per_frequency = (0..n_frequencies)
        .map(|f| find_lobes(grid, &w, &gains[f * n..(f + 1) * n], params, f))
        .collect::<Result<Vec<_>>>()?;
    let nf = n_frequencies as f64;
    let mean_ml = per_frequency
        .iter()
        .map(|l| l.mainlobe_sensitivity)
        .sum::<f64>()
        / nf;
    let mean_sl = per_frequency
        .iter()
        .map(|l| l.sidelobe_sensitivity)
        .sum::<f64>()
        / nf;
    Ok(LobeAnalysis {
        strong_sidelobes: mean_sl >= params.strong_ratio * mean_ml,
        mean_mainlobe_sensitivity: mean_ml,
        mean_sidelobe_sensitivity: mean_sl,
        per_frequency,
    })
}

impl LobeAnalysis {
    /// Overlaps of the mainlobe between adjacent frequencies, and their mean.
    pub fn mainlobe_overlaps(&self, solid_angles: &[f64]) -> Result<(Vec<f64>, f64)> {
        let r: Vec<&Region> = self.per_frequency.iter().map(|l| &l.mainlobe).collect();
        adjacent_overlaps(&r, solid_angles, "mainlobe")
    }

    /// Overlaps of the dominant sidelobe between adjacent frequencies, and their mean.
    /// A frequency without a sidelobe contributes an empty region (overlap 0 with a
    /// non-empty neighbour; two empty neighbours are an error).
    pub fn sidelobe_overlaps(&self, solid_angles: &[f64]) -> Result<(Vec<f64>, f64)> {
        let empty = Region::default();
        let r: Vec<&Region> = self
            .per_frequency
            .iter()
            .map(|l| l.dominant.as_ref().map_or(&empty, |d| &d.region))
            .collect();
        adjacent_overlaps(&r, solid_angles, "dominant sidelobe")
    }
}

/// Centre direction of the mainlobe's peak cell.
pub fn peak_direction(grid: &dyn SphericalGrid, l: &FrequencyLobes) -> Direction {
    grid.centre(l.peak_cell)
}
