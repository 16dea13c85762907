//! Resampling a field from one spherical grid to another: each target cell takes the
//! source grid's interpolated value at its centre ([`SphericalGrid::interpolate`]:
//! bilinear in azimuth/elevation, local linear least squares on HEALPix). Both schemes
//! are second order for smooth fields; resample linear gains (or real and imaginary parts
//! separately), not dB.

use crate::error::Result;
use crate::grid::SphericalGrid;
use crate::region::check_len;

/// Values of `values` (on `from`) at the cell centres of `to`.
pub fn resample(
    from: &dyn SphericalGrid,
    values: &[f64],
    to: &dyn SphericalGrid,
) -> Result<Vec<f64>> {
    check_len(from, values.len(), "values to resample")?;
    Ok((0..to.len())
        .map(|i| from.interpolate(values, to.centre(i)))
        .collect())
}
