//! What several examples share (not an example itself: cargo runs only `examples/*.rs`).

/// The numeric command-line arguments after the program name; panics on one that is not
/// a number (these are benchmark drivers, not user tools).
pub fn numeric_args() -> Vec<f64> {
    std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .unwrap_or_else(|_| panic!("argument {a:?}: expected a number"))
        })
        .collect()
}

/// Unit vectors of the 10° azimuth × elevation grid with both poles (19 × 36 directions),
/// the grid the far-field timings use.
#[allow(dead_code)]
pub fn grid_10deg() -> Vec<[f64; 3]> {
    (0..=18)
        .flat_map(|e| {
            (0..36).map(move |a| {
                acoustics::farfield::direction(
                    (a as f64 * 10.0 - 180.0).to_radians(),
                    (e as f64 * 10.0 - 90.0).to_radians(),
                )
            })
        })
        .collect()
}

/// A cube of free space `[-l, l]³` sampled at `ppw` nodes per wavelength at `f` Hz
/// (the solver's speed of sound): the layout of the free-field examples.
#[allow(dead_code)]
pub struct CubeCase {
    pub lambda: f64,
    /// Wavenumber, rad/m.
    pub k: f64,
    /// Grid spacing, m.
    pub h: f64,
    /// Half-size of the cube, m.
    pub l: f64,
}

#[allow(dead_code)]
impl CubeCase {
    /// `half` is the cube's half-size in wavelengths.
    pub fn new(f: f64, ppw: f64, half: f64) -> Self {
        let lambda = acoustics::grid::SPEED_OF_SOUND / f;
        CubeCase {
            lambda,
            k: 2.0 * std::f64::consts::PI / lambda,
            h: lambda / ppw,
            l: half * lambda,
        }
    }
}

/// The free-space monopole e^{ikr}/(4πr) at `p` of a source at `x0`.
#[allow(dead_code)]
pub fn monopole(p: [f64; 3], x0: [f64; 3], k: f64) -> num_complex::Complex64 {
    let r = ((p[0] - x0[0]).powi(2) + (p[1] - x0[1]).powi(2) + (p[2] - x0[2]).powi(2)).sqrt();
    num_complex::Complex64::from_polar(1.0 / (4.0 * std::f64::consts::PI * r), k * r)
}
