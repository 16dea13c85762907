//! Beampatterns: complex far-field values per direction per frequency.
//!
//! Directions follow SOFA: azimuth counter-clockwise from +x in the horizontal (x, y)
//! plane, elevation from that plane towards +z; stored here in radians.
//! Time convention e^{−iωt}: the far field is u(r x̂) ≈ u∞(x̂) e^{ikr}/r.

use num_complex::Complex64;

/// The far-field pattern of one shape at several frequencies.
#[derive(Clone, Debug, PartialEq)]
pub struct Beampattern {
    /// Frequencies, hertz.
    pub frequencies_hz: Vec<f64>,
    /// Directions as `[azimuth, elevation]`, radians.
    pub directions_rad: Vec<[f64; 2]>,
    /// Far-field amplitude u∞, frequency-major: `values[f * directions.len() + d]`.
    pub values: Vec<Complex64>,
    /// Source position (the ear-canal point), metres, in the shape's frame.
    pub source_m: [f64; 3],
}

impl Beampattern {
    /// Far-field values at frequency index `f`.
    pub fn at_frequency(&self, f: usize) -> &[Complex64] {
        let n = self.directions_rad.len();
        &self.values[f * n..(f + 1) * n]
    }
}
