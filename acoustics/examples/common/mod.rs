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
