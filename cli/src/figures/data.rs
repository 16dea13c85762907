//! Plain data behind each figure. Every struct is (de)serialisable, so a figure can be
//! drawn from a JSON result file (`pinna figure KIND --data FILE.json`) as well as from
//! memory. Units: SI (metres, hertz); angles in degrees; gains in dB.

use serde::{Deserialize, Serialize};

/// θ selection (thesis Fig. 4.3): matching RMS and normalised smoothness over a θ sweep.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ThetaSelectionData {
    /// θ of the sweep (> 0; drawn on a log axis).
    pub theta: Vec<f64>,
    /// Landmark matching RMS per θ, metres.
    pub rms_m: Vec<f64>,
    /// Normalised smoothness per θ (0 = undeformed CT model, 1 = upper saturation).
    pub smoothness: Vec<f64>,
    /// Fitted polynomial evaluated at each θ of the sweep (`deform::theta_selection::Selection::fitted`).
    pub fitted: Vec<f64>,
    /// Threshold on the normalised smoothness (0.25 for the thesis' 25 % rule).
    pub threshold: f64,
    /// The chosen θ.
    pub chosen_theta: f64,
    /// Optional title; a default is used when absent.
    #[serde(default)]
    pub title: Option<String>,
}

/// θ from the stereo error model (`deform::theta_selection`, rules `discrepancy` and `upre`):
/// landmark RMS over the sweep against the noise level, and for `upre` the estimated
/// landmark prediction error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NoiseRuleData {
    /// θ of the sweep (> 0; drawn on a log axis).
    pub theta: Vec<f64>,
    /// Landmark matching RMS per θ, metres.
    pub rms_m: Vec<f64>,
    /// √(tr Σ / m): the RMS to the landmarks the true shape would have, metres.
    pub noise_rms_m: f64,
    /// √(max(risk, 0)/m) per θ: the estimated RMS of the fitted landmarks to the true
    /// ones, metres; empty to leave it out.
    #[serde(default)]
    pub predicted_rms_m: Vec<f64>,
    /// The rule's name, for the legend (e.g. "discrepancy", "upre").
    pub rule: String,
    /// The chosen θ.
    pub chosen_theta: f64,
    /// Optional title; a default is used when absent.
    #[serde(default)]
    pub title: Option<String>,
}

/// A triangle surface: vertex positions (metres) and 0-based vertex indices.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SurfaceMesh {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[usize; 3]>,
}

/// Camera of the orthographic surface views: the direction the camera looks *from*.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct View {
    /// Azimuth of the camera position, degrees, counter-clockwise from +x.
    pub azimuth_deg: f64,
    /// Elevation of the camera position, degrees above the x–y plane.
    pub elevation_deg: f64,
}

impl Default for View {
    fn default() -> Self {
        // In front of the ear (which faces +x after alignment), a little to the side and above.
        View {
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
        }
    }
}

/// Curvature distribution on a surface (thesis Fig. 4.2).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CurvatureData {
    pub surface: SurfaceMesh,
    /// Curvature per vertex, 1/m (same length as `surface.vertices`).
    pub curvature: Vec<f64>,
    /// Histogram bins (default 40).
    #[serde(default)]
    pub bins: Option<usize>,
    #[serde(default)]
    pub view: Option<View>,
    #[serde(default)]
    pub title: Option<String>,
}

/// A regular azimuth/elevation grid covering the sphere, laid out as `lobes::AzElGrid`:
/// cell `(row, col)` has index `row * n_az + col`, row 0 is the southernmost, column 0
/// starts at `az_start_deg`; centres at `az_start + (col + ½)·360/n_az`,
/// `−90 + (row + ½)·180/n_el`. SOFA convention: azimuth counter-clockwise from +x,
/// elevation from the horizontal plane.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct AzElGridSpec {
    pub n_az: usize,
    pub n_el: usize,
    #[serde(default = "default_az_start")]
    pub az_start_deg: f64,
}

fn default_az_start() -> f64 {
    -180.0
}

impl AzElGridSpec {
    pub fn len(&self) -> usize {
        self.n_az * self.n_el
    }
    pub fn d_az(&self) -> f64 {
        360.0 / self.n_az as f64
    }
    pub fn d_el(&self) -> f64 {
        180.0 / self.n_el as f64
    }
    /// Centre (azimuth, elevation) of cell `(row, col)`, degrees.
    pub fn centre(&self, row: usize, col: usize) -> (f64, f64) {
        (
            self.az_start_deg + (col as f64 + 0.5) * self.d_az(),
            -90.0 + (row as f64 + 0.5) * self.d_el(),
        )
    }
    /// Cell containing direction (azimuth, elevation) in degrees.
    pub fn cell_of(&self, az: f64, el: f64) -> usize {
        let c = ((az - self.az_start_deg).rem_euclid(360.0) / self.d_az()) as usize;
        let r = ((el + 90.0) / self.d_el()).floor().max(0.0) as usize;
        r.min(self.n_el - 1) * self.n_az + c.min(self.n_az - 1)
    }
}

/// One beampattern map (thesis Fig. 6.1).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BeampatternMapData {
    pub grid: AzElGridSpec,
    /// Gain per cell, dB (any reference; drawn relative to the maximum).
    pub gain_db: Vec<f64>,
    /// Cells of the mainlobe (−3 dB region around the maximum).
    pub mainlobe: Vec<bool>,
    /// Cells of the sidelobes.
    pub sidelobe: Vec<bool>,
    pub frequency_hz: f64,
    /// Lowest dB (relative to the maximum) of the colour scale (default −30).
    #[serde(default)]
    pub floor_db: Option<f64>,
    #[serde(default)]
    pub title: Option<String>,
}

/// The gain map of one frequency.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrequencyMap {
    pub frequency_hz: f64,
    pub gain_db: Vec<f64>,
}

/// One panel of [`ContourPanelsData`]: all frequencies of one instant.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ContourPanel {
    /// Panel label, e.g. "instant 3".
    pub label: String,
    pub maps: Vec<FrequencyMap>,
}

/// Contours at `level_db` below each map's maximum, all frequencies per panel, coloured
/// blue (lowest frequency) → red (highest), one panel per instant (thesis Fig. 6.8).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ContourPanelsData {
    pub grid: AzElGridSpec,
    /// Contour level relative to each map's maximum, dB (default −6).
    #[serde(default)]
    pub level_db: Option<f64>,
    pub panels: Vec<ContourPanel>,
    #[serde(default)]
    pub title: Option<String>,
}

/// One line pair of [`SensitivityData`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SensitivitySeries {
    /// e.g. "70 kHz" or "mean".
    pub label: String,
    /// Mainlobe total sensitivity per instant (`None` = not available).
    pub mainlobe: Vec<Option<f64>>,
    /// Sidelobe total sensitivity per instant (`None` = no sidelobe).
    pub sidelobe: Vec<Option<f64>>,
}

/// Total sensitivity of mainlobe and sidelobes over the cycle (thesis Fig. 6.6).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SensitivityData {
    /// Instant numbers (x axis).
    pub instants: Vec<f64>,
    pub series: Vec<SensitivitySeries>,
    /// y-axis label (default "total sensitivity").
    #[serde(default)]
    pub unit: Option<String>,
    #[serde(default)]
    pub title: Option<String>,
}

/// Two-sample KS result.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ks {
    pub statistic: f64,
    pub pvalue: f64,
}

/// Histograms of mainlobe vs sidelobe mean overlap (thesis Fig. 6.7).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OverlapData {
    /// Mean beam overlap of mainlobes of adjacent frequencies, one value per shape.
    pub mainlobe: Vec<f64>,
    pub sidelobe: Vec<f64>,
    pub ks: Ks,
    /// Bins over [0, 1] (default 20).
    #[serde(default)]
    pub bins: Option<usize>,
    #[serde(default)]
    pub title: Option<String>,
}

/// One instant of [`ShapesData`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShapeInstant {
    pub label: String,
    /// Vertex positions at this instant (same count and order as the reference).
    pub vertices: Vec<[f64; 3]>,
}

/// Fitted shapes over the cycle (thesis Fig. 4.4): one shared triangulation, per-instant
/// vertex positions, one panel per instant side by side.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShapesData {
    pub triangles: Vec<[usize; 3]>,
    pub instants: Vec<ShapeInstant>,
    #[serde(default)]
    pub view: Option<View>,
    /// Panels per row (default: all in one row up to 5).
    #[serde(default)]
    pub columns: Option<usize>,
    #[serde(default)]
    pub title: Option<String>,
}

/// One sample of an [`EcdfPanel`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EcdfSeries {
    /// Legend text, e.g. "mainlobe" or "bat1"; the sample size is appended.
    pub label: String,
    /// The values (mean beam overlaps, in [0, 1]).
    pub values: Vec<f64>,
}

/// One panel of [`EcdfPanelsData`]: the empirical CDFs of two samples and their KS test.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EcdfPanel {
    /// Panel title, e.g. "bat1" or "bat1 vs rest, mainlobe".
    pub label: String,
    /// First sample (blue, solid) and second (red, dashed).
    pub first: EcdfSeries,
    pub second: EcdfSeries,
    /// The KS test of the two, shown under the label; `None`: "no test".
    #[serde(default)]
    pub ks: Option<Ks>,
}

/// Empirical CDFs of mean beam overlaps, two samples per panel (e.g. mainlobe vs
/// sidelobe of each individual, or an individual vs the rest): the batch report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EcdfPanelsData {
    pub panels: Vec<EcdfPanel>,
    /// Panels per row (default: up to 3).
    #[serde(default)]
    pub columns: Option<usize>,
    /// x-axis label (default "mean beam overlap of adjacent frequencies").
    #[serde(default)]
    pub x_label: Option<String>,
    #[serde(default)]
    pub title: Option<String>,
}
