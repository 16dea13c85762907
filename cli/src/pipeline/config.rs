//! The `cycle.toml` and `batch.toml` files: what they hold, their units, and every
//! check made before any long computation starts.
//!
//! Units are part of the key names (`_mm`, `_khz`, `_deg`, `_gb`, `_px`); a value that
//! looks like it was given in another unit (Hz for `_khz`, metres for `_mm`) is an error
//! that names the key and the fix. Unknown keys are errors (a typo must not silently
//! become a default). Paths are relative to the folder of the config file.
//!
//! ```toml
//! [input]
//! ct = "phantom/ct.h5"                     # labelled volume: HDF5, NRRD, a slice or DICOM folder
//! calibration = "phantom/calibration.json" # stereo rig: OpenCV model (.json) or DLT coefficients (.csv)
//! observations = "phantom/observations.csv" # frame,id,xl,yl,xr,yr; a DLTdv xypts.csv; a DeepLabCut folder
//! # calibration_units = "mm"              # length unit of the calibration (default "m")
//! # cameras = [1, 3]                      # the two cameras of a larger rig that triangulate (default [1, 2])
//! correspondence = "phantom/correspondence.csv" # ct_id,observed_id
//! ear_canal_mm = [0.0, 0.0, 2.0]           # CT frame, millimetres
//! truth = "phantom/truth.h5"               # optional: ground truth, scores the fits
//!
//! [fit]
//! theta = "auto"          # or a number: the scaled penalty weight θ (eq. 3.26)
//! measure = "energy"      # energy | curvature: the smoothness the 25 % rule uses
//! weighting = "identity"  # identity | covariance (stereo error model, eq. 3.51)
//!
//! [acoustics]
//! frequencies_khz = [60, 65, 70, 75, 80]
//! # grid: own grid per frequency; with no resolution key the default, validated on ear
//! # geometry: 18 nodes/λ with the spacing capped at 0.25 mm (0.25 mm up to 76 kHz)
//! # nodes_per_wavelength = 21  # λ_f/ppw at every frequency (NO cap unless max_grid_mm)
//! # max_grid_mm = 0.25         # cap on the spacing; or grid_mm: one spacing for all
//!
//! [lobes]                    # optional; these are the defaults
//! directivity = "amplitude"  # amplitude | power: D of the total sensitivity (eq. 6.1)
//! strong_ratio = 3.0         # strong sidelobes: mean T_SL ≥ strong_ratio × mean T_ML
//! ks_sample = "strong_sidelobes" # strong_sidelobes (thesis) | with_sidelobe: KS shapes
//!
//! [output]
//! dir = "cycle-out"
//! ```

use super::acoustic::{VALIDATED_MAX_SPACING_M, VALIDATED_PPW};
use anyhow::{bail, Context, Result};
use deform::stereo::CameraPair;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Speed of sound used to turn frequencies into wavelengths, m/s (as the solver).
const SPEED_OF_SOUND: f64 = acoustics::grid::SPEED_OF_SOUND;

/// Finest direction grid accepted, degrees: 721 × 1440 ≈ 1 M directions.
pub const MIN_DIRECTION_STEP_DEG: f64 = 0.25;

/// Fewest acoustic grid nodes per wavelength the solver accepts at the highest frequency.
pub const MIN_NODES_PER_WAVELENGTH: f64 = 3.0;

/// `[input]`: the data of one recorded cycle.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InputSection {
    /// Labelled CT volume (tissue 1, landmark dots 2).
    pub ct: PathBuf,
    /// Stereo calibration: OpenCV JSON, or easyWand/DLTdv DLT coefficients (CSV).
    pub calibration: PathBuf,
    /// Length unit of the calibration (`"m"` or `"mm"`: OpenCV's `T`, the DLT world
    /// frame); default metres.
    #[serde(default)]
    pub calibration_units: Option<String>,
    /// Landmark pixels per frame: `frame,id,xl,yl,xr,yr`, a DLTdv `xypts.csv`, or a
    /// folder of DeepLabCut CSVs, one per camera (`deform::stereo::tracks`).
    pub observations: PathBuf,
    /// The two cameras that triangulate, `[left, right]`, numbered from 1 as the DLT
    /// file's columns and the tracks' cameras; default `[1, 2]`.
    #[serde(default)]
    pub cameras: Option<[usize; 2]>,
    /// `ct_id,observed_id`.
    pub correspondence: PathBuf,
    /// Ear-canal entrance (the receiver point, by reciprocity the source), CT frame, mm.
    pub ear_canal_mm: [f64; 3],
    /// Optional ground truth (`/nodes_m [T, n, 3]`, as `pinna phantom` writes).
    #[serde(default)]
    pub truth: Option<PathBuf>,
}

/// `"auto"` or a number, as TOML gives it (`theta = "auto"`, `theta = 12.5`, and a
/// number written as a string); `None` is `"auto"`. `what` names the expected number.
fn auto_or_number(
    raw: AutoOrNumber,
    key: &str,
    what: &str,
) -> std::result::Result<Option<f64>, String> {
    match raw {
        AutoOrNumber::Number(v) => Ok(Some(v)),
        AutoOrNumber::Text(s) if s == "auto" => Ok(None),
        AutoOrNumber::Text(s) => s
            .parse::<f64>()
            .map(Some)
            .map_err(|_| format!("{key} = \"{s}\": expected \"auto\" or {what}")),
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum AutoOrNumber {
    Number(f64),
    Text(String),
}

/// θ rule: `"auto"` (the 25 % rule of thesis ch. 4), `"discrepancy"` (Morozov's
/// discrepancy principle on the stereo error model), `"upre"` (least unbiased
/// predictive risk; both in `deform::theta_selection`; both may choose the rigid fit),
/// `"joint"` (the whole cycle at once, `deform::fit::joint`) or a fixed value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum ThetaRule {
    Auto,
    Discrepancy,
    Upre,
    /// The joint fit of the whole cycle (`deform::fit::joint`): stereo covariances,
    /// temporal smoothness, regularisation by the evidence.
    Joint,
    Fixed(f64),
}

impl ThetaRule {
    fn parse(raw: AutoOrNumber, key: &str) -> std::result::Result<Self, String> {
        match raw {
            AutoOrNumber::Text(s) if s == "discrepancy" => Ok(ThetaRule::Discrepancy),
            AutoOrNumber::Text(s) if s == "upre" => Ok(ThetaRule::Upre),
            AutoOrNumber::Text(s) if s == "joint" => Ok(ThetaRule::Joint),
            other => auto_or_number(
                other,
                key,
                "\"discrepancy\", \"upre\", \"joint\" or a positive number",
            )
            .map(|v| v.map_or(ThetaRule::Auto, ThetaRule::Fixed)),
        }
    }
}

impl<'de> Deserialize<'de> for ThetaRule {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        ThetaRule::parse(AutoOrNumber::deserialize(d)?, "theta").map_err(serde::de::Error::custom)
    }
}

impl std::str::FromStr for ThetaRule {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        ThetaRule::parse(AutoOrNumber::Text(s.into()), "--theta")
    }
}

/// Smoothness measure of the θ rule.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Measure {
    /// Surface stretching energy above the antitragus (eq. 3.30–3.45).
    Energy,
    /// Mean maximum principal curvature above the antitragus (A.3.4).
    Curvature,
}

/// Landmark weights S.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Weighting {
    /// S = I.
    Identity,
    /// S_r = Σ_r⁻¹ from the stereo error model, normalised to mean trace 3.
    Covariance,
}

/// What a landmark's model displacement `(HU)_r` is (`deform::landmark_selection`).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Footprint {
    /// The centre of the one element carrying the dot's centroid (thesis eq. 3.17).
    Element,
    /// The mean over the centres of all the dot's voxels.
    Dot,
}

/// Where the smoothness is measured: above the antitragus.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Antitragus {
    /// Thesis A.3.3: PCA alignment and the plane sweep.
    Auto,
    /// Height along the CT z axis, mm.
    HeightMm(f64),
}

impl<'de> Deserialize<'de> for Antitragus {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        auto_or_number(
            AutoOrNumber::deserialize(d)?,
            "antitragus_top_mm",
            "a height in mm",
        )
        .map(|v| v.map_or(Antitragus::Auto, Antitragus::HeightMm))
        .map_err(serde::de::Error::custom)
    }
}

impl std::str::FromStr for Antitragus {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        auto_or_number(
            AutoOrNumber::Text(s.into()),
            "--antitragus-top-mm",
            "a height in mm",
        )
        .map(|v| v.map_or(Antitragus::Auto, Antitragus::HeightMm))
    }
}

/// `[fit]`: the elastic fit and the θ rule.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FitSection {
    pub theta: ThetaRule,
    pub measure: Measure,
    pub weighting: Weighting,
    /// Normalised-smoothness level that picks θ (thesis: 0.25).
    pub threshold: f64,
    /// Discrepancy rule: θ is the smallest with Σ‖rᵢ‖² ≤ τ·Σ tr Σᵢ (default τ = 1).
    pub discrepancy_tau: f64,
    /// Sweep range of θ, `[low, high]`.
    pub theta_range: [f64; 2],
    /// Number of log-spaced θ values.
    pub theta_count: usize,
    /// The reference (most upright) frame the CT landmarks are registered to.
    pub reference_frame: usize,
    /// Stereo pixel noise, standard deviation in pixels (isotropic).
    pub pixel_sigma_px: f64,
    /// Top of the antitragus: `"auto"` or a CT-frame height in mm.
    pub antitragus_top_mm: Antitragus,
    /// Poisson ratio ν of the elastic model (E = 1: θ is scaled by trace K).
    pub poisson_ratio: f64,
    /// Curvature measure: the mean k_max is taken over at most this many surface
    /// vertices (every k-th, k = ⌈vertices / this⌉; each keeps its full neighbourhood);
    /// 0 = all vertices.
    pub curvature_max_vertices: usize,
    /// Take each frame's rigid motion out before the elastic fit (a Kabsch fit of the
    /// CT landmarks to the frame's, then the fit of the residual in that moving frame;
    /// `deform::fit::frame` module doc). `false` (default) is the thesis: one
    /// registration, the whole displacement fitted by linear elasticity.
    pub separate_rigid_motion: bool,
    /// Landmark model displacement: one element (thesis eq. 3.17, default) or the mean
    /// over the dot's voxels.
    pub landmark_footprint: Footprint,
    /// Registration of the CT landmarks to the reference frame: `kabsch` (thesis
    /// 3.1.3, default) or `weighted` (by the inverse stereo covariances).
    pub registration: Registration,
    /// The 25 % rule's span: from the undeformed measure to the upper plateau
    /// (`saturation`, default; thesis 4.1–4.2) or to the largest value observed over the
    /// sweep (`maximum`; thesis Fig. 4.3 caption).
    pub threshold_span: ThresholdSpan,
    /// The joint fit's rigid motion per instant (`fit.theta = "joint"`): `finite` (a
    /// proper rigid motion per instant, the deformation fitted in the moving frames,
    /// default) or `linearised` (the rigid modes of the landmark stiffness only).
    pub joint_motion: JointMotion,
    /// The joint fit's strain-energy weight: `instant` (one α per instant, each chosen
    /// by the evidence, default) or `shared` (one α for the cycle).
    pub joint_alpha: JointAlpha,
}

/// The joint fit's rigid motion per instant (`deform::fit::joint` module doc, J4).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum JointMotion {
    /// A proper rigid motion per instant, the deformation in its moving frame (J4).
    Finite,
    /// Only the linearised rigid modes of the landmark stiffness (J1).
    Linearised,
}

/// The joint fit's strain-energy weight (`deform::fit::joint` module doc, J5).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum JointAlpha {
    /// One α per instant, each by the evidence (J5).
    Instant,
    /// One α for the whole cycle (J1).
    Shared,
}

/// The span of the 25 % rule (`deform::theta_selection::Span`).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ThresholdSpan {
    /// To the mean of the upper plateau (thesis 4.1–4.2, "upper saturation values").
    Saturation,
    /// To the largest value over the sweep (thesis Fig. 4.3, "maximum … observed").
    Maximum,
}

/// How the CT landmarks are registered to the reference frame (`deform::registration`).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Registration {
    /// Kabsch: least squares in the Euclidean norm (thesis 3.1.3).
    Kabsch,
    /// Least squares weighted by the inverse stereo covariances (`kabsch_weighted`):
    /// the depth, ~10× less precise than the image plane, weighs ~100× less.
    Weighted,
}

impl Default for FitSection {
    fn default() -> Self {
        Self {
            theta: ThetaRule::Auto,
            measure: Measure::Energy,
            weighting: Weighting::Identity,
            threshold: 0.25,
            discrepancy_tau: 1.0,
            theta_range: [1e-3, 1e6],
            theta_count: 64,
            reference_frame: 0,
            pixel_sigma_px: 1.0,
            antitragus_top_mm: Antitragus::Auto,
            poisson_ratio: 0.3,
            curvature_max_vertices: 50_000,
            separate_rigid_motion: false,
            landmark_footprint: Footprint::Element,
            joint_motion: JointMotion::Finite,
            joint_alpha: JointAlpha::Instant,
            registration: Registration::Kabsch,
            threshold_span: ThresholdSpan::Saturation,
        }
    }
}

impl FitSection {
    /// `[fit]` as `Serialize` records it (`summary.json`'s `settings.fit`). The derived
    /// `Serialize` tags the two rules (`"Auto"`, `{"Fixed": 12.5}`, `{"HeightMm": 4.0}`)
    /// while `Deserialize` reads their TOML spelling (`"auto"` or a number); the record
    /// is turned back into the TOML spelling and read by the same parser, so its checks
    /// hold for both.
    pub fn from_record<'de, D: serde::Deserializer<'de>>(
        d: D,
    ) -> std::result::Result<Self, D::Error> {
        let mut v = serde_json::Value::deserialize(d)?;
        for key in ["theta", "antitragus_top_mm"] {
            if let Some(x) = v.get_mut(key) {
                *x = match x.take() {
                    // "Auto" → "auto", "Discrepancy" → "discrepancy", …
                    serde_json::Value::String(s) => s.to_lowercase().into(),
                    // {"Fixed": θ} → θ, {"HeightMm": h} → h
                    serde_json::Value::Object(m) if m.len() == 1 => {
                        m.into_iter().next().map(|(_, x)| x).unwrap_or_default()
                    }
                    other => other,
                };
            }
        }
        FitSection::deserialize(v).map_err(serde::de::Error::custom)
    }
}

/// `[acoustics]`: the Helmholtz solves and the direction grid.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AcousticsSection {
    /// Frequencies, kHz, increasing (overlaps are between neighbours).
    pub frequencies_khz: Vec<f64>,
    /// Grid nodes per wavelength of each frequency (each frequency has its own grid).
    /// Default: [`VALIDATED_PPW`] with the spacing capped at [`VALIDATED_MAX_SPACING_M`]
    /// (0.25 mm up to 76 kHz, 18 nodes/λ above), the resolution validated on ear
    /// geometry with the cut boundary. Given without `max_grid_mm`: λ_f/ppw, no cap.
    pub nodes_per_wavelength: Option<f64>,
    /// Largest grid spacing, mm: a frequency whose λ/ppw is coarser is solved at this
    /// spacing (default with neither given: the validated cap, 0.25 mm).
    pub max_grid_mm: Option<f64>,
    /// Or one grid spacing for all frequencies, mm (every frequency must be resolved by it).
    pub grid_mm: Option<f64>,
    /// Air between the shape's box and the PML, mm; default
    /// [`acoustics::grid::DEFAULT_MARGIN_WAVELENGTHS`] wavelengths of each grid's
    /// frequency, the margin the default resolution was validated with.
    pub margin_mm: Option<f64>,
    /// Step of the azimuth/elevation direction grid, degrees (a divisor of 180).
    pub direction_step_deg: f64,
    /// Memory for concurrent solves, GB (default: 80 % of what is available).
    pub memory_gb: Option<f64>,
    /// Sound-hard boundary: `"cut"` (cut cells against the shape's smooth surface,
    /// second order; the default) or `"staircase"` (conservative voxelisation).
    #[serde(default = "default_boundary")]
    pub boundary: String,
}

fn default_boundary() -> String {
    "cut".into()
}

impl Default for AcousticsSection {
    fn default() -> Self {
        Self {
            frequencies_khz: vec![60.0, 65.0, 70.0, 75.0, 80.0],
            nodes_per_wavelength: None,
            max_grid_mm: None,
            grid_mm: None,
            margin_mm: None,
            direction_step_deg: 5.0,
            memory_gb: None,
            boundary: default_boundary(),
        }
    }
}

/// `[lobes]`: the lobe statistics of thesis 6.1 (`lobes::lobe`, `lobes::sample`), as
/// written; [`check_lobes`] turns it into [`LobeSettings`].
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LobesSection {
    /// D of the total sensitivity (thesis eq. 6.1): `"amplitude"` (D = |p|, default) or
    /// `"power"` (D = |p|²); the thesis does not say which (`lobes::lobe::Directivity`).
    pub directivity: String,
    /// Strong sidelobes (thesis 6.1, "an average total sensitivity across frequency
    /// three times greater than that of the mainlobe"): mean T_SL ≥ this × mean T_ML, in
    /// the chosen directivity (default 3).
    pub strong_ratio: f64,
    /// Shapes of the KS test of mainlobe vs sidelobe mean overlaps: `"strong_sidelobes"`
    /// (the thesis, default) or `"with_sidelobe"` (every shape with a sidelobe); both
    /// samples always come from the same shapes (`lobes::sample`).
    pub ks_sample: String,
}

impl Default for LobesSection {
    fn default() -> Self {
        let p = lobes::lobe::LobeParams::default();
        Self {
            directivity: p.directivity.name().into(),
            strong_ratio: p.strong_ratio,
            ks_sample: lobes::sample::KsSelection::default().name().into(),
        }
    }
}

/// `[lobes]` after validation.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct LobeSettings {
    /// Lobe thresholds (the crate's defaults), directivity and strong-sidelobe ratio.
    #[serde(flatten)]
    pub params: lobes::lobe::LobeParams,
    /// Which shapes enter the KS test.
    pub ks_sample: lobes::sample::KsSelection,
}

/// A `lobes` enum from the name it serialises as (`lobes` gives `FromStr`, not
/// `Deserialize`).
pub(crate) fn from_name<'de, D, T>(d: D) -> std::result::Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    String::deserialize(d)?
        .parse()
        .map_err(serde::de::Error::custom)
}

impl<'de> Deserialize<'de> for LobeSettings {
    /// Reads what `Serialize` writes (`summary.json`'s `settings.lobes`: the flattened
    /// `LobeParams` and `ks_sample`, enums by name), not the `[lobes]` section.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Record {
            mainlobe_drop_db: f64,
            sidelobe_floor_db: f64,
            sidelobe_drop_db: f64,
            strong_ratio: f64,
            #[serde(deserialize_with = "from_name")]
            directivity: lobes::lobe::Directivity,
            #[serde(deserialize_with = "from_name")]
            ks_sample: lobes::sample::KsSelection,
        }
        let r = Record::deserialize(d)?;
        Ok(LobeSettings {
            params: lobes::lobe::LobeParams {
                mainlobe_drop_db: r.mainlobe_drop_db,
                sidelobe_floor_db: r.sidelobe_floor_db,
                sidelobe_drop_db: r.sidelobe_drop_db,
                strong_ratio: r.strong_ratio,
                directivity: r.directivity,
            },
            ks_sample: r.ks_sample,
        })
    }
}

/// `[output]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Output folder (created).
    pub dir: PathBuf,
}

/// A `cycle.toml` (one `[input]`) or a `batch.toml` (`[[cycle]]` entries): the same
/// settings around the two kinds of input; the loaders require the one their file has.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    #[serde(default)]
    pub fit: FitSection,
    #[serde(default)]
    pub acoustics: AcousticsSection,
    #[serde(default)]
    pub lobes: LobesSection,
    pub output: OutputSection,
    /// A `cycle.toml`'s one cycle.
    pub input: Option<InputSection>,
    /// A `batch.toml`'s cycles.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cycle: Vec<BatchCycle>,
}

/// One `[[cycle]]` of a `batch.toml`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BatchCycle {
    /// Individual (bat) the cycle belongs to: statistics are per individual and pooled.
    pub individual: String,
    /// Name of the cycle, unique within the individual.
    pub name: String,
    pub input: InputSection,
}

/// How the acoustic grid of a solve is chosen.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
pub enum GridResolution {
    /// `nodes_per_wavelength`: each frequency is solved on its own grid of spacing
    /// λ_f/ppw with a PML sized for λ_f, so every frequency meets the same accuracy bar
    /// and the lower ones get coarser, smaller grids.
    NodesPerWavelength(f64),
    /// The default, or `nodes_per_wavelength` with `max_grid_mm`: each frequency on its
    /// own grid as above, but no grid coarser than `max_spacing_m` (m): frequency f gets
    /// [`acoustics::grid::nodes_per_wavelength_at`] nodes per wavelength.
    NodesPerWavelengthCapped {
        nodes_per_wavelength: f64,
        max_spacing_m: f64,
    },
    /// `grid_mm` (here in m): one grid for all frequencies of the job, this spacing, the
    /// PML sized for the lowest frequency.
    Spacing(f64),
}

/// Acoustic settings after validation, in SI units. `Deserialize` reads what `Serialize`
/// writes (`summary.json`'s `settings.acoustics`), not the `[acoustics]` section.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct Acoustics {
    pub frequencies_hz: Vec<f64>,
    pub resolution: GridResolution,
    /// Air margin, m; `None`: [`acoustics::grid::DEFAULT_MARGIN_WAVELENGTHS`] of each
    /// grid's highest frequency ([`Acoustics::margin_for`]).
    pub margin_m: Option<f64>,
    pub direction_step_deg: f64,
    /// `"cut"` or `"staircase"` ([`AcousticsSection::boundary`]).
    pub boundary: String,
    /// Memory budget for concurrent solves, bytes (not recorded: 0 when deserialised).
    #[serde(skip)]
    pub memory_bytes: u64,
}

impl Acoustics {
    /// The air margin of a grid sized for `frequencies_hz`, m.
    pub fn margin_for(&self, frequencies_hz: &[f64]) -> f64 {
        self.margin_m.unwrap_or_else(|| {
            let f_max = frequencies_hz.iter().cloned().fold(0.0, f64::max);
            acoustics::grid::DEFAULT_MARGIN_WAVELENGTHS * SPEED_OF_SOUND / f_max
        })
    }

    /// Nodes per wavelength of the grid that solves `frequency_hz`.
    pub fn nodes_per_wavelength_at(&self, frequency_hz: f64) -> f64 {
        match self.resolution {
            GridResolution::NodesPerWavelength(p) => p,
            GridResolution::NodesPerWavelengthCapped {
                nodes_per_wavelength,
                max_spacing_m,
            } => acoustics::grid::nodes_per_wavelength_at(
                frequency_hz,
                nodes_per_wavelength,
                Some(max_spacing_m),
            ),
            GridResolution::Spacing(h) => SPEED_OF_SOUND / frequency_hz / h,
        }
    }

    /// The least nodes per wavelength of the job's grids, at its highest frequency (what
    /// the resolution check reads).
    pub fn nodes_per_wavelength(&self) -> f64 {
        let f_max = self.frequencies_hz.iter().cloned().fold(0.0, f64::max);
        self.nodes_per_wavelength_at(f_max)
    }

    /// The largest spacing of the job's grids, m (at its lowest frequency).
    pub fn largest_spacing_m(&self) -> f64 {
        self.frequencies_hz
            .iter()
            .map(|&f| SPEED_OF_SOUND / f / self.nodes_per_wavelength_at(f))
            .fold(0.0, f64::max)
    }
}

/// One cycle after validation: absolute paths, SI units.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Cycle {
    pub individual: String,
    pub name: String,
    pub ct: PathBuf,
    pub calibration: PathBuf,
    /// Metres per length unit of the calibration (1, or 1e-3 for millimetres).
    pub calibration_unit_m: f64,
    /// The two cameras that triangulate.
    pub cameras: CameraPair,
    pub observations: PathBuf,
    pub correspondence: PathBuf,
    pub truth: Option<PathBuf>,
    pub ear_canal_m: [f64; 3],
    /// Output folder of this cycle.
    pub out: PathBuf,
}

/// A validated job: one or more cycles with shared settings.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Job {
    pub fit: FitSection,
    pub acoustics: Acoustics,
    pub cycles: Vec<Cycle>,
    /// Top output folder.
    pub out: PathBuf,
}

fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = deform::limits::read_text(path)
        .with_context(|| format!("{}: cannot read the config file", path.display()))?;
    toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// A config file read with its `[lobes]` checked, the folder its paths are relative to
/// and its output folder.
struct Loaded {
    file: PipelineFile,
    lobes: LobeSettings,
    base: PathBuf,
    out: PathBuf,
}

fn load_file(path: &Path) -> Result<Loaded> {
    let file: PipelineFile = read_toml(path)?;
    let lobes = check_lobes(&file.lobes, path)?;
    let base = base_dir(path);
    let out = base.join(&file.output.dir);
    Ok(Loaded {
        file,
        lobes,
        base,
        out,
    })
}

impl Loaded {
    /// The job of `cycles` with the file's checked `[fit]` and `[acoustics]`.
    fn job(self, path: &Path, cycles: Vec<Cycle>) -> Result<(Job, LobeSettings)> {
        let job = Job {
            fit: check_fit(&self.file.fit, path)?,
            acoustics: check_acoustics(&self.file.acoustics, path)?,
            cycles,
            out: self.out,
        };
        Ok((job, self.lobes))
    }
}

/// Reads and validates a `cycle.toml` and its `[lobes]` (which only the collection
/// reads: the tasks' keys do not hold it).
pub fn load_cycle_with_lobes(path: &Path) -> Result<(Job, LobeSettings)> {
    let loaded = load_file(path)?;
    if !loaded.file.cycle.is_empty() {
        bail!(
            "{}: [[cycle]] entries: expected one [input] section in a cycle.toml ([[cycle]] lists belong in a batch.toml, for `pinna batch`)",
            path.display()
        );
    }
    let Some(input) = &loaded.file.input else {
        bail!(
            "{}: no [input] section: a cycle.toml names its CT, mesh, calibration and observations there",
            path.display()
        );
    };
    let cycle = resolve_input(
        input,
        &loaded.base,
        path,
        "input",
        String::new(),
        String::new(),
        loaded.out.clone(),
    )?;
    loaded.job(path, vec![cycle])
}

/// Reads and validates a `batch.toml` (without its `[lobes]`: [`load_batch_with_lobes`]);
/// each cycle's results go to `DIR/<individual>/<name>`.
pub fn load_batch(path: &Path) -> Result<Job> {
    Ok(load_batch_with_lobes(path)?.0)
}

/// Reads and validates a `batch.toml` and its `[lobes]`.
pub fn load_batch_with_lobes(path: &Path) -> Result<(Job, LobeSettings)> {
    let loaded = load_file(path)?;
    let (file, base, out) = (&loaded.file, &loaded.base, &loaded.out);
    if file.input.is_some() {
        bail!(
            "{}: an [input] section: expected [[cycle]] entries in a batch.toml (one [input] is a cycle.toml, for `pinna cycle`)",
            path.display()
        );
    }
    if file.cycle.is_empty() {
        bail!("{}: no [[cycle]] entries", path.display());
    }
    let mut seen = std::collections::HashSet::new();
    let mut cycles = Vec::new();
    for (i, c) in file.cycle.iter().enumerate() {
        for (key, v) in [("individual", &c.individual), ("name", &c.name)] {
            if v.is_empty()
                || !v
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
                || v.starts_with('.')
            {
                bail!(
                    "{}: cycle[{i}].{key} = \"{v}\": expected a non-empty name of letters, digits, - _ . (it names a folder)",
                    path.display()
                );
            }
        }
        if !seen.insert((c.individual.clone(), c.name.clone())) {
            bail!(
                "{}: cycle[{i}]: individual \"{}\" has two cycles named \"{}\"",
                path.display(),
                c.individual,
                c.name
            );
        }
        cycles.push(resolve_input(
            &c.input,
            base,
            path,
            &format!("cycle[{i}].input"),
            c.individual.clone(),
            c.name.clone(),
            out.join(&c.individual).join(&c.name),
        )?);
    }
    loaded.job(path, cycles)
}

/// The folder of a config file (its paths are relative to it): `.` for a bare name.
pub fn config_dir(path: &Path) -> PathBuf {
    base_dir(path)
}

fn base_dir(path: &Path) -> PathBuf {
    let parent = path.parent().unwrap_or(Path::new("."));
    if parent.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        parent.to_path_buf()
    }
}

fn resolve_input(
    input: &InputSection,
    base: &Path,
    config: &Path,
    section: &str,
    individual: String,
    name: String,
    out: PathBuf,
) -> Result<Cycle> {
    let file = |key: &str, rel: &Path| -> Result<PathBuf> {
        let p = base.join(rel);
        match std::fs::metadata(&p) {
            Ok(_) => Ok(p),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
                "{}: {section}.{key} = \"{}\": no such file (paths are relative to {}); give the path of the existing file",
                config.display(),
                rel.display(),
                base.display()
            ),
            // A symlink loop, a permission problem, …: say what it is, not "no such file".
            Err(e) => bail!(
                "{}: {section}.{key} = \"{}\": cannot open {}: {e}",
                config.display(),
                rel.display(),
                p.display()
            ),
        }
    };
    let canal = input.ear_canal_mm;
    if canal.iter().any(|v| !v.is_finite()) {
        bail!(
            "{}: {section}.ear_canal_mm = {canal:?}: expected three finite numbers (mm)",
            config.display()
        );
    }
    let calibration_unit_m = calibration_unit(input.calibration_units.as_deref())
        .map_err(|e| anyhow::anyhow!("{}: {section}.calibration_units {e}", config.display()))?;
    let cameras = match input.cameras {
        None => CameraPair::default(),
        Some([l, r]) => CameraPair::new(l, r).map_err(|e| {
            anyhow::anyhow!("{}: {section}.cameras = [{l}, {r}]: {e}", config.display())
        })?,
    };
    Ok(Cycle {
        individual,
        name,
        ct: file("ct", &input.ct)?,
        calibration: file("calibration", &input.calibration)?,
        calibration_unit_m,
        cameras,
        observations: file("observations", &input.observations)?,
        correspondence: file("correspondence", &input.correspondence)?,
        truth: input.truth.as_ref().map(|t| file("truth", t)).transpose()?,
        ear_canal_m: canal.map(|v| v * 1e-3),
        out,
    })
}

/// Metres per unit of `calibration_units` (`None` → metres).
pub fn calibration_unit(units: Option<&str>) -> Result<f64> {
    match units {
        None | Some("m") => Ok(1.0),
        Some("mm") => Ok(1e-3),
        Some(other) => bail!("= \"{other}\": expected \"m\" or \"mm\""),
    }
}

/// Checks `[fit]`.
pub fn check_fit(fit: &FitSection, config: &Path) -> Result<FitSection> {
    let c = config.display();
    if let ThetaRule::Fixed(t) = fit.theta {
        if !(t > 0.0 && t.is_finite()) {
            bail!("{c}: fit.theta = {t}: expected \"auto\", \"discrepancy\", \"upre\" or a positive number");
        }
    }
    if !(fit.threshold > 0.0 && fit.threshold < 1.0) {
        bail!(
            "{c}: fit.threshold = {}: expected a fraction in (0, 1), e.g. 0.25 (not a percentage)",
            fit.threshold
        );
    }
    if !(fit.discrepancy_tau > 0.0 && fit.discrepancy_tau.is_finite()) {
        bail!(
            "{c}: fit.discrepancy_tau = {}: expected a positive factor on the noise bound Σ tr Σᵢ (default 1)",
            fit.discrepancy_tau
        );
    }
    let [lo, hi] = fit.theta_range;
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        bail!("{c}: fit.theta_range = [{lo}, {hi}]: expected 0 < low < high");
    }
    if fit.theta_count < 8 {
        bail!(
            "{c}: fit.theta_count = {}: expected at least 8 (the degree-5 fit needs points)",
            fit.theta_count
        );
    }
    if !(fit.pixel_sigma_px > 0.0 && fit.pixel_sigma_px < 100.0) {
        bail!(
            "{c}: fit.pixel_sigma_px = {}: expected a pixel standard deviation in (0, 100)",
            fit.pixel_sigma_px
        );
    }
    if let Antitragus::HeightMm(h) = fit.antitragus_top_mm {
        if !h.is_finite() {
            bail!("{c}: fit.antitragus_top_mm = {h}: expected \"auto\" or a height in mm");
        }
    }
    if !(fit.poisson_ratio > -1.0 && fit.poisson_ratio < 0.5) {
        bail!(
            "{c}: fit.poisson_ratio = {}: expected a value in (−1, 0.5)",
            fit.poisson_ratio
        );
    }
    Ok(fit.clone())
}

/// Checks `[lobes]`: every error names the key, the value and the choices.
pub fn check_lobes(l: &LobesSection, config: &Path) -> Result<LobeSettings> {
    let c = config.display();
    let directivity = l.directivity.parse::<lobes::lobe::Directivity>().map_err(|_| {
        anyhow::anyhow!(
            "{c}: lobes.directivity = {:?}: expected \"amplitude\" (D = |p|, the default) or \"power\" (D = |p|²), the directivity D of the total sensitivity (thesis eq. 6.1)",
            l.directivity
        )
    })?;
    let ks_sample = l.ks_sample.parse::<lobes::sample::KsSelection>().map_err(|_| {
        anyhow::anyhow!(
            "{c}: lobes.ks_sample = {:?}: expected \"strong_sidelobes\" (the thesis: only shapes with strong sidelobes, the default) or \"with_sidelobe\" (every shape with a sidelobe)",
            l.ks_sample
        )
    })?;
    if !(l.strong_ratio.is_finite() && l.strong_ratio > 0.0) {
        bail!(
            "{c}: lobes.strong_ratio = {}: expected a finite positive ratio of mean sidelobe to mean mainlobe total sensitivity (thesis: 3)",
            l.strong_ratio
        );
    }
    Ok(LobeSettings {
        params: lobes::lobe::LobeParams {
            directivity,
            strong_ratio: l.strong_ratio,
            ..lobes::lobe::LobeParams::default()
        },
        ks_sample,
    })
}

/// Checks `[acoustics]` and turns it into SI units.
pub fn check_acoustics(a: &AcousticsSection, config: &Path) -> Result<Acoustics> {
    let c = config.display();
    let f = &a.frequencies_khz;
    if f.len() < 2 {
        bail!(
            "{c}: acoustics.frequencies_khz = {f:?}: give at least two frequencies (overlaps are between neighbours)"
        );
    }
    for &v in f {
        if v > 1000.0 {
            bail!(
                "{c}: acoustics.frequencies_khz contains {v}: that looks like Hz; frequencies are in kHz (write {} for {v} Hz)",
                v / 1e3
            );
        }
        if !(1.0..=500.0).contains(&v) {
            bail!("{c}: acoustics.frequencies_khz contains {v}: expected 1–500 kHz");
        }
    }
    if f.windows(2).any(|w| w[1] <= w[0]) {
        bail!("{c}: acoustics.frequencies_khz = {f:?}: expected strictly increasing values");
    }
    let f_max = f[f.len() - 1] * 1e3;
    let resolution = match (a.nodes_per_wavelength, a.grid_mm) {
        (Some(_), Some(_)) => {
            bail!("{c}: acoustics: give nodes_per_wavelength or grid_mm, not both")
        }
        (None, Some(_)) if a.max_grid_mm.is_some() => {
            bail!("{c}: acoustics: max_grid_mm caps the spacing of nodes_per_wavelength's grids; with grid_mm the spacing is given (remove one)")
        }
        (None, Some(h)) => {
            if h < 0.01 && h > 0.0 {
                bail!("{c}: acoustics.grid_mm = {h}: that looks like metres; the spacing is in mm (write {})", h * 1e3);
            }
            if !(h > 0.0 && h <= 10.0) {
                bail!("{c}: acoustics.grid_mm = {h}: expected a spacing in (0, 10] mm");
            }
            let h_m = h * 1e-3;
            let ppw = SPEED_OF_SOUND / f_max / h_m;
            if ppw < MIN_NODES_PER_WAVELENGTH {
                let f_ok = SPEED_OF_SOUND / (MIN_NODES_PER_WAVELENGTH * h_m) / 1e3;
                let h_ok = SPEED_OF_SOUND / (MIN_NODES_PER_WAVELENGTH * f_max) * 1e3;
                bail!(
                    "{c}: acoustics.frequencies_khz: {} kHz is not resolved by grid_mm = {h} ({ppw:.2} nodes per wavelength, at least {MIN_NODES_PER_WAVELENGTH} needed); keep frequencies ≤ {f_ok:.1} kHz or set grid_mm ≤ {h_ok:.3}",
                    f_max / 1e3
                );
            }
            GridResolution::Spacing(h_m)
        }
        (ppw_given, None) => {
            let ppw = ppw_given.unwrap_or(VALIDATED_PPW);
            if !(MIN_NODES_PER_WAVELENGTH..=100.0).contains(&ppw) {
                bail!(
                    "{c}: acoustics.nodes_per_wavelength = {ppw}: expected {MIN_NODES_PER_WAVELENGTH}–100 (the default, {VALIDATED_PPW} with a spacing of at most {:.3} mm and the cut boundary, is validated on ear geometry, see BENCHMARKS.md)",
                    VALIDATED_MAX_SPACING_M * 1e3
                );
            }
            match (ppw_given, a.max_grid_mm) {
                (Some(_), None) => GridResolution::NodesPerWavelength(ppw),
                (_, max_mm) => {
                    let max_m = match max_mm {
                        None => VALIDATED_MAX_SPACING_M,
                        Some(m) if m > 0.0 && m < 0.01 => bail!(
                            "{c}: acoustics.max_grid_mm = {m}: that looks like metres; the spacing is in mm (write {})",
                            m * 1e3
                        ),
                        Some(m) if m > 0.0 && m <= 10.0 => m * 1e-3,
                        Some(m) => {
                            bail!("{c}: acoustics.max_grid_mm = {m}: expected a spacing in (0, 10] mm")
                        }
                    };
                    GridResolution::NodesPerWavelengthCapped {
                        nodes_per_wavelength: ppw,
                        max_spacing_m: max_m,
                    }
                }
            }
        }
    };
    if a.boundary != "cut" && a.boundary != "staircase" {
        bail!(
            "{c}: acoustics.boundary = {:?}: expected \"cut\" or \"staircase\"",
            a.boundary
        );
    }
    if let Some(m) = a.margin_mm {
        if m > 0.0 && m < 0.05 {
            bail!(
                "{c}: acoustics.margin_mm = {m}: that looks like metres; the margin is in mm (write {})",
                m * 1e3
            );
        }
        if !(m > 0.0 && m <= 100.0) {
            bail!("{c}: acoustics.margin_mm = {m}: expected (0, 100] mm");
        }
    }
    let s = a.direction_step_deg;
    if s > 0.0 && s < MIN_DIRECTION_STEP_DEG {
        let directions = (180.0 / s + 1.0) * (360.0 / s);
        let hint = deform::limits::unit_slip(s, MIN_DIRECTION_STEP_DEG..=90.0, "degrees")
            .map(|h| format!(" ({h})"))
            .unwrap_or_default();
        bail!(
            "{c}: acoustics.direction_step_deg = {s}: {directions:.3e} directions per beampattern; expected a step of at least {MIN_DIRECTION_STEP_DEG} degrees (at most ≈ 1 M directions){hint}"
        );
    }
    if !(s > 0.0 && s <= 90.0 && (180.0 / s - (180.0 / s).round()).abs() < 1e-9) {
        bail!(
            "{c}: acoustics.direction_step_deg = {s}: expected a divisor of 180 degrees (e.g. 1, 2, 5, 10)"
        );
    }
    let memory_bytes = match a.memory_gb {
        Some(g) if g > 0.0 && g.is_finite() => (g * 1e9) as u64,
        Some(g) => bail!("{c}: acoustics.memory_gb = {g}: expected a positive number of GB"),
        // 80 % of the available memory (8 GB when unknown), as for every input read.
        None => deform::limits::MemoryBudget::default().bytes,
    };
    Ok(Acoustics {
        frequencies_hz: f.iter().map(|v| v * 1e3).collect(),
        resolution,
        margin_m: a.margin_mm.map(|m| m * 1e-3),
        direction_step_deg: s,
        boundary: a.boundary.clone(),
        memory_bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acoustics(text: &str) -> Result<Acoustics> {
        let a: AcousticsSection = toml::from_str(text)?;
        check_acoustics(&a, Path::new("c.toml"))
    }

    /// `[input] cameras` picks a pair of a larger rig; a pair of one camera is refused
    /// naming the key.
    #[test]
    fn input_cameras_are_a_pair_of_two() {
        let input = |cameras: &str| -> InputSection {
            toml::from_str(&format!(
                "ct = \"ct.h5\"\ncalibration = \"c.csv\"\nobservations = \"o.csv\"\n\
                 correspondence = \"k.csv\"\near_canal_mm = [0, 0, 0]\n{cameras}"
            ))
            .unwrap()
        };
        let resolve = |i: &InputSection| {
            resolve_input(
                i,
                Path::new("/no/such"),
                Path::new("c.toml"),
                "input",
                String::new(),
                String::new(),
                PathBuf::new(),
            )
        };
        let e = format!("{:#}", resolve(&input("cameras = [2, 2]")).unwrap_err());
        assert!(
            e.contains("c.toml")
                && e.contains("input.cameras = [2, 2]")
                && e.contains("two different"),
            "{e}"
        );
        // A valid pair gets as far as the files.
        let e = format!("{:#}", resolve(&input("cameras = [1, 3]")).unwrap_err());
        assert!(e.contains("input.ct") && e.contains("no such file"), "{e}");
        assert_eq!(input("").cameras, None);
    }

    /// `cycle.toml` and `batch.toml` share one file type; each loader refuses the other
    /// kind's input, naming the file and where that input belongs, before any file it
    /// names is opened.
    #[test]
    fn each_loader_refuses_the_other_kind_of_input() {
        let dir = tempfile::tempdir().unwrap();
        let input = "ct = \"ct.h5\"\ncalibration = \"c.json\"\nobservations = \"o.csv\"\n\
                     correspondence = \"k.csv\"\near_canal_mm = [0, 0, 0]\n";
        let write = |name: &str, body: String| {
            let p = dir.path().join(name);
            std::fs::write(&p, format!("{body}[output]\ndir = \"out\"\n")).unwrap();
            p
        };
        let err = |r: Result<(Job, LobeSettings)>| format!("{:#}", r.expect_err("an error"));
        let batch_entry =
            format!("[[cycle]]\nindividual = \"b1\"\nname = \"c1\"\n[cycle.input]\n{input}");

        let p = write("cycle.toml", batch_entry.clone());
        let e = err(load_cycle_with_lobes(&p));
        assert!(
            e.contains("cycle.toml") && e.contains("[[cycle]] entries") && e.contains("batch.toml"),
            "{e}"
        );
        let p = write("empty.toml", String::new());
        let e = err(load_cycle_with_lobes(&p));
        assert!(
            e.contains("empty.toml") && e.contains("no [input] section"),
            "{e}"
        );

        let p = write("batch.toml", format!("[input]\n{input}"));
        let e = err(load_batch_with_lobes(&p));
        assert!(
            e.contains("batch.toml")
                && e.contains("an [input] section")
                && e.contains("pinna cycle"),
            "{e}"
        );
        let p = write("none.toml", String::new());
        let e = err(load_batch_with_lobes(&p));
        assert!(
            e.contains("none.toml") && e.contains("no [[cycle]] entries"),
            "{e}"
        );
        // The right kind gets as far as the files it names.
        let p = write("ok.toml", batch_entry);
        let e = err(load_batch_with_lobes(&p));
        assert!(
            e.contains("cycle[0].input.ct") && e.contains("no such file"),
            "{e}"
        );
    }

    #[test]
    fn hertz_in_a_khz_key_is_named() {
        let e = acoustics("frequencies_khz = [60000, 80000]").unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("frequencies_khz") && msg.contains("looks like Hz"),
            "{msg}"
        );
    }

    #[test]
    fn unresolved_frequency_names_the_fix() {
        // 1 mm spacing: 343/(80e3·1e-3) = 4.3 ppw is fine; at 150 kHz it is 2.3.
        assert!(acoustics("frequencies_khz = [60, 80]\ngrid_mm = 1.0").is_ok());
        let msg = format!(
            "{:#}",
            acoustics("frequencies_khz = [60, 150]\ngrid_mm = 1.0").unwrap_err()
        );
        assert!(
            msg.contains("not resolved") && msg.contains("grid_mm ≤"),
            "{msg}"
        );
    }

    /// Without `margin_mm` each grid's margin is 0.3 of its own wavelength (the margin
    /// of the validation runs); a given margin is used as it is, in mm; metres are named.
    #[test]
    fn margin_defaults_to_a_third_of_a_wavelength_per_grid() {
        let a = acoustics("frequencies_khz = [60, 80]").unwrap();
        assert_eq!(a.margin_m, None);
        assert!((a.margin_for(&[80e3]) - 0.3 * 343.0 / 80e3).abs() < 1e-12);
        assert!((a.margin_for(&[60e3]) - 0.3 * 343.0 / 60e3).abs() < 1e-12);
        let a = acoustics("frequencies_khz = [60, 80]\nmargin_mm = 2.5").unwrap();
        assert_eq!(a.margin_for(&[80e3]), 2.5e-3);
        let msg = format!("{:#}", acoustics("margin_mm = 0.002").unwrap_err());
        assert!(msg.contains("margin_mm") && msg.contains("metres"), "{msg}");
    }

    #[test]
    fn spacing_from_nodes_per_wavelength() {
        let a = acoustics("frequencies_khz = [60, 80]\nnodes_per_wavelength = 10").unwrap();
        assert_eq!(a.resolution, GridResolution::NodesPerWavelength(10.0));
    }

    /// Without a resolution a cycle runs at the one validated on ear geometry, with
    /// the cut boundary (issue 14 item 4), not at a demonstration resolution: 18 nodes/λ
    /// capped at 0.25 mm, i.e. 22.9 nodes/λ at 60 kHz.
    #[test]
    fn default_resolution_is_the_validated_one() {
        let a = acoustics("frequencies_khz = [60, 80]").unwrap();
        assert_eq!(
            a.resolution,
            GridResolution::NodesPerWavelengthCapped {
                nodes_per_wavelength: VALIDATED_PPW,
                max_spacing_m: VALIDATED_MAX_SPACING_M
            }
        );
        assert_eq!(a.boundary, "cut");
        assert!((a.nodes_per_wavelength_at(60e3) - 343.0 / 60e3 / 0.25e-3).abs() < 1e-12);
        assert_eq!(a.nodes_per_wavelength_at(80e3), 18.0);
        assert!(super::super::acoustic::job_resolution_check(&a).validated_on_ear_geometry);
        // 18 nodes/λ given alone has no cap, and is too coarse at 60 kHz
        let a = acoustics("frequencies_khz = [60, 80]\nnodes_per_wavelength = 18").unwrap();
        assert_eq!(a.resolution, GridResolution::NodesPerWavelength(18.0));
        assert!(!super::super::acoustic::job_resolution_check(&a).validated_on_ear_geometry);
        // a cap of one's own, in mm; metres and grid_mm beside it are refused
        let a =
            acoustics("frequencies_khz = [60, 80]\nnodes_per_wavelength = 12\nmax_grid_mm = 0.3")
                .unwrap();
        assert!((a.largest_spacing_m() - 0.3e-3).abs() < 1e-15);
        let msg = format!("{:#}", acoustics("max_grid_mm = 0.0003").unwrap_err());
        assert!(
            msg.contains("max_grid_mm") && msg.contains("metres"),
            "{msg}"
        );
        let msg = format!(
            "{:#}",
            acoustics("grid_mm = 0.2\nmax_grid_mm = 0.3").unwrap_err()
        );
        assert!(
            msg.contains("max_grid_mm") && msg.contains("with grid_mm"),
            "{msg}"
        );
    }

    #[test]
    fn unknown_key_and_wrong_type_are_named() {
        let e = toml::from_str::<AcousticsSection>("frequency_khz = [60]").unwrap_err();
        assert!(e.to_string().contains("frequency_khz"), "{e}");
        let e = toml::from_str::<AcousticsSection>("frequencies_khz = \"60 kHz\"").unwrap_err();
        assert!(e.to_string().contains("frequencies_khz"), "{e}");
    }

    fn lobes_section(text: &str) -> Result<LobeSettings> {
        let l: LobesSection = toml::from_str(text)?;
        check_lobes(&l, Path::new("c.toml"))
    }

    #[test]
    fn lobes_section_defaults_and_choices() {
        let d = lobes_section("").unwrap();
        assert_eq!(d, LobeSettings::default());
        assert_eq!(d.params.directivity, lobes::lobe::Directivity::Amplitude);
        assert_eq!(d.params.strong_ratio, 3.0);
        assert_eq!(d.ks_sample, lobes::sample::KsSelection::StrongSidelobes);
        let p = lobes_section(
            "directivity = \"power\"\nstrong_ratio = 2.5\nks_sample = \"with_sidelobe\"",
        )
        .unwrap();
        assert_eq!(p.params.directivity, lobes::lobe::Directivity::Power);
        assert_eq!(p.params.strong_ratio, 2.5);
        assert_eq!(p.ks_sample, lobes::sample::KsSelection::WithSidelobe);
        // the other thresholds stay the crate's
        assert_eq!(p.params.sidelobe_floor_db, 15.0);
    }

    #[test]
    fn bad_lobes_keys_are_named_with_value_and_choices() {
        let e = format!(
            "{:#}",
            lobes_section("directivity = \"intensity\"").unwrap_err()
        );
        assert!(
            e.contains("lobes.directivity = \"intensity\"") && e.contains("\"power\""),
            "{e}"
        );
        let e = format!("{:#}", lobes_section("ks_sample = \"all\"").unwrap_err());
        assert!(
            e.contains("lobes.ks_sample = \"all\"") && e.contains("\"with_sidelobe\""),
            "{e}"
        );
        for bad in ["0", "-3", "nan", "inf"] {
            let e = format!(
                "{:#}",
                lobes_section(&format!("strong_ratio = {bad}")).unwrap_err()
            );
            assert!(
                e.contains("lobes.strong_ratio") && e.contains("positive"),
                "{bad}: {e}"
            );
        }
        let e = toml::from_str::<LobesSection>("strong = 3.0").unwrap_err();
        assert!(e.to_string().contains("strong"), "{e}");
    }

    #[test]
    fn theta_rule_parses() {
        let f: FitSection = toml::from_str("theta = \"auto\"").unwrap();
        assert_eq!(f.theta, ThetaRule::Auto);
        let f: FitSection = toml::from_str("theta = 12.5").unwrap();
        assert_eq!(f.theta, ThetaRule::Fixed(12.5));
        let f: FitSection = toml::from_str("theta = \"discrepancy\"").unwrap();
        assert_eq!(f.theta, ThetaRule::Discrepancy);
        assert_eq!(
            "discrepancy".parse::<ThetaRule>(),
            Ok(ThetaRule::Discrepancy)
        );
        assert_eq!("upre".parse::<ThetaRule>(), Ok(ThetaRule::Upre));
        assert_eq!("joint".parse::<ThetaRule>(), Ok(ThetaRule::Joint));
        let e = toml::from_str::<FitSection>("theta = \"soon\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("discrepancy"), "{e}");
        let bad = FitSection {
            theta: ThetaRule::Fixed(-1.0),
            ..FitSection::default()
        };
        assert!(check_fit(&bad, Path::new("c.toml")).is_err());
        let bad = FitSection {
            discrepancy_tau: 0.0,
            ..FitSection::default()
        };
        let e = check_fit(&bad, Path::new("c.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("fit.discrepancy_tau"), "{e}");
    }
}
