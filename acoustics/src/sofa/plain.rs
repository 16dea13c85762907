//! Plain-HDF5 beampattern files (`format` = "pinna-beampattern-1"; layout in the
//! parent module's doc).

use super::hdf5_io::{
    create_for_writing, dataset, h5err, open_for_reading, read_f64, write_str_attr,
};
use super::{check, Result, SofaError};
use crate::beampattern::Beampattern;
use num_complex::Complex64;
use std::path::Path;

/// Writes `bp` as plain HDF5 (see the module doc for the dataset names).
pub fn write_hdf5(target: &Path, bp: &Beampattern) -> Result<()> {
    check(bp)?;
    pinna_util::write_atomic(target, |path| {
        let f = create_for_writing(path)?;
        write_hdf5_into(path, &f, bp)?;
        f.close().map_err(|e| h5err(path, "closing the file", e))
    })
}

/// The plain-HDF5 beampattern datasets and root attributes of [`write_hdf5`], into an
/// open file (the solution files of [`crate::solution`] add their group beside them).
pub(crate) fn write_hdf5_into(path: &Path, f: &hdf5::File, bp: &Beampattern) -> Result<()> {
    let (nf, nd) = (bp.frequencies_hz.len(), bp.directions_rad.len());
    for (k, v) in [
        ("format", "pinna-beampattern-1"),
        ("time_convention", "exp(-i omega t)"),
        ("far_field", "u(r x) ~ u_inf(x) exp(i k r) / r"),
    ] {
        write_str_attr(path, f.id(), k, v)?;
    }
    dataset(path, f, "frequencies_hz", &[nf], &bp.frequencies_hz)?;
    let d: Vec<f64> = bp
        .directions_rad
        .iter()
        .flat_map(|d| [d[0], d[1]])
        .collect();
    dataset(path, f, "directions_rad", &[nd, 2], &d)?;
    let re: Vec<f64> = bp.values.iter().map(|v| v.re).collect();
    let im: Vec<f64> = bp.values.iter().map(|v| v.im).collect();
    dataset(path, f, "values_re", &[nf, nd], &re)?;
    dataset(path, f, "values_im", &[nf, nd], &im)?;
    dataset(path, f, "source_m", &[3], &bp.source_m)?;
    Ok(())
}

/// Reads a file written by [`write_hdf5`]; no dataset larger than `budget_bytes` (as
/// float64) is read.
pub fn read_hdf5(path: &Path, budget_bytes: u64) -> Result<Beampattern> {
    let fmt = |field: &str, problem: String| SofaError::Format {
        path: path.to_path_buf(),
        field: field.into(),
        problem,
    };
    let f = open_for_reading(path)?;
    let (freqs, _) = read_f64(path, &f, "frequencies_hz", budget_bytes)?;
    let (d, dshape) = read_f64(path, &f, "directions_rad", budget_bytes)?;
    if dshape.len() != 2 || dshape[1] != 2 {
        return Err(fmt(
            "directions_rad",
            format!("shape {dshape:?}; expected [D, 2]"),
        ));
    }
    let (re, rs) = read_f64(path, &f, "values_re", budget_bytes)?;
    let (im, is) = read_f64(path, &f, "values_im", budget_bytes)?;
    let want = vec![freqs.len(), dshape[0]];
    if rs != want || is != want {
        return Err(fmt(
            "values_re/values_im",
            format!("shapes {rs:?} / {is:?}; expected {want:?}"),
        ));
    }
    let (s, _) = read_f64(path, &f, "source_m", budget_bytes)?;
    if s.len() != 3 {
        return Err(fmt("source_m", format!("{} values; expected 3", s.len())));
    }
    let bp = Beampattern {
        frequencies_hz: freqs,
        directions_rad: d.chunks(2).map(|c| [c[0], c[1]]).collect(),
        values: re
            .iter()
            .zip(&im)
            .map(|(&a, &b)| Complex64::new(a, b))
            .collect(),
        source_m: [s[0], s[1], s[2]],
    };
    check(&bp).map_err(|e| fmt("data", e.to_string()))?;
    Ok(bp)
}
