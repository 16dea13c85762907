//! Beampattern files: SOFA (AES69, convention FreeFieldDirectivityTF 1.1) and plain HDF5.
//!
//! **SOFA layout** (netCDF-4 on HDF5, readable by `sofar.read_sofa(path, verify=True)`):
//! dimensions M = 1 (one measurement), R = directions, N = frequencies, C = 3, I = 1,
//! E = 1. Directions are receivers on a sphere around the radiating ear:
//! `ReceiverPosition` [R×C] spherical (azimuth °, elevation °, radius 1 m; SOFA
//! convention: azimuth counter-clockwise from +x, elevation from the horizontal plane);
//! `N` [N] frequencies in hertz; `Data.Real`, `Data.Imag` [M×R×N] the far-field amplitude
//! u∞ (u(r x̂) ≈ u∞(x̂) e^{ikr}/r, time convention e^{−iωt}: tools assuming e^{+jωt} must
//! conjugate); `EmitterPosition` [E×C] the source (ear-canal) point in metres, cartesian,
//! or the centre of a velocity patch (the global `SourceType` says which:
//! [`SofaMetadata::for_excitation`]).
//! Source, listener and their views are the identity frame at the origin.
//! The netCDF dimensions are HDF5 dimension scales: the HDF5 high-level library's
//! `H5DSset_scale`/`H5DSattach_scale` (Debian `libhdf5_hl`, called through `extern "C"`
//! because hdf5-metno does not bind them); dimensions that are not variables carry
//! netCDF's NAME "This is a netCDF dimension but not a netCDF variable." followed by the
//! length in ten characters. String attributes are fixed-length (netCDF NC_CHAR).
//!
//! **Plain HDF5 layout** (`write_hdf5` / `read_hdf5`): datasets `frequencies_hz` [F],
//! `directions_rad` [D×2] (azimuth, elevation in radians), `values_re`, `values_im` [F×D]
//! (frequency-major as `Beampattern::values`), `source_m` [3]; root attributes
//! `format` = "pinna-beampattern-1", `time_convention` = "exp(-i omega t)",
//! `far_field` = "u(r x) ~ u_inf(x) exp(i k r) / r".
//!
//! Writers write to a temporary file beside the target and rename it into place, so a
//! failure never leaves a partial file.

use crate::beampattern::Beampattern;
use num_complex::Complex64;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the beampattern file formats.
#[derive(Debug, Error)]
pub enum SofaError {
    /// An HDF5 (or OpenEXR) call failed while `action`; the library's own error is kept
    /// as the source (anyhow's `{:#}` prints it after this message).
    #[error("{path}: HDF5 error while {action}")]
    Hdf5 {
        path: PathBuf,
        action: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The file is readable but not what was expected.
    #[error("{path}: {field}: {problem}")]
    Format {
        path: PathBuf,
        field: String,
        problem: String,
    },
    /// A beampattern with no frequency or no direction.
    #[error("beampattern: {frequencies} frequencies and {directions} directions; expected at least one of each")]
    Empty {
        frequencies: usize,
        directions: usize,
    },
    /// The values do not fill the frequency × direction table.
    #[error("beampattern: {values} values; expected frequencies × directions = {frequencies} × {directions} = {}", .frequencies * .directions)]
    ValueCount {
        values: usize,
        frequencies: usize,
        directions: usize,
    },
    /// A frequency that is not a positive number of hertz.
    #[error("beampattern: frequency {index} is {hz}; expected a positive number of hertz")]
    Frequency { index: usize, hz: f64 },
    /// Not one far field per frequency.
    #[error("{farfields} far fields for {frequencies} frequencies; expected one per frequency")]
    FarFieldCount {
        farfields: usize,
        frequencies: usize,
    },
    /// A gain map needs the directions to be a full azimuth × elevation lattice.
    #[error("gain map: the {directions} directions are not a full azimuth × elevation lattice ({azimuths} azimuths, {elevations} elevations)")]
    NotALattice {
        directions: usize,
        azimuths: usize,
        elevations: usize,
    },
    /// A gain map's lattice holds a direction twice.
    #[error("gain map: direction {index} repeats azimuth {azimuth_rad:.6} rad, elevation {elevation_rad:.6} rad")]
    RepeatedDirection {
        index: usize,
        azimuth_rad: f64,
        elevation_rad: f64,
    },
    /// A gain map is normalised to the peak: a zero or non-finite far field has none.
    #[error("gain map: the far field at {hz} Hz is zero or not finite (peak |u∞| = {peak})")]
    NoPeak { hz: f64, peak: f64 },
    /// File system error (rename, remove).
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub(crate) type Result<T> = std::result::Result<T, SofaError>;

/// Free-text metadata of a SOFA file (all mandatory in FreeFieldDirectivityTF; empty
/// values are replaced by "unknown").
#[derive(Clone, Debug)]
pub struct SofaMetadata {
    pub title: String,
    pub author_contact: String,
    pub organization: String,
    pub license: String,
    pub database_name: String,
    pub source_type: String,
    pub source_manufacturer: String,
    pub comment: String,
}

impl Default for SofaMetadata {
    fn default() -> Self {
        Self {
            title: "pinna beampattern".into(),
            author_contact: "unknown".into(),
            organization: "unknown".into(),
            license: "No license provided, ask the author for permission".into(),
            database_name: "pinna".into(),
            source_type: "Helmholtz FEM, point source at the ear-canal entrance (receiver beampattern by reciprocity)".into(),
            source_manufacturer: "pinna acoustics".into(),
            comment: "Data is the far-field amplitude u_inf with u(r x) ~ u_inf(x) exp(ikr)/r, time convention exp(-i omega t).".into(),
        }
    }
}

impl SofaMetadata {
    /// The default metadata with `SourceType` describing `excitation`: a point source at
    /// the ear-canal entrance (EmitterPosition; the receiver beampattern by reciprocity),
    /// or a rigid velocity patch around EmitterPosition (its radius and velocity; the
    /// radiated far field).
    pub fn for_excitation(excitation: &crate::source::Excitation) -> Self {
        let mut meta = Self::default();
        if let crate::source::Excitation::RigidPatch { radius_m, velocity } = *excitation {
            meta.source_type = format!(
                "Helmholtz FEM, rigid velocity patch: the air-boundary faces within {radius_m} m of EmitterPosition move with velocity ({}, {}, {}) (radiated far field)",
                velocity[0], velocity[1], velocity[2]
            );
        }
        meta
    }
}

mod grid;
mod hdf5_io;
mod plain;

pub use grid::{read_sofa_directions, SofaGrid};
use hdf5_io::{attach, set_scale};
pub(crate) use hdf5_io::{
    create_for_writing, dataset, h5err, open_for_reading, read_f64, read_str_attr, write_str_attr,
};
pub(crate) use plain::write_hdf5_into;
pub use plain::{read_hdf5, write_hdf5};

pub(crate) fn check(bp: &Beampattern) -> Result<()> {
    let (nf, nd) = (bp.frequencies_hz.len(), bp.directions_rad.len());
    if nf == 0 || nd == 0 {
        return Err(SofaError::Empty {
            frequencies: nf,
            directions: nd,
        });
    }
    if bp.values.len() != nf * nd {
        return Err(SofaError::ValueCount {
            values: bp.values.len(),
            frequencies: nf,
            directions: nd,
        });
    }
    if let Some(i) = bp
        .frequencies_hz
        .iter()
        .position(|f| !(f.is_finite() && *f > 0.0))
    {
        return Err(SofaError::Frequency {
            index: i,
            hz: bp.frequencies_hz[i],
        });
    }
    Ok(())
}

/// Writes `bp` as a SOFA FreeFieldDirectivityTF 1.1 file (see the module doc).
pub fn write_sofa(target: &Path, bp: &Beampattern, meta: &SofaMetadata) -> Result<()> {
    check(bp)?;
    pinna_util::write_atomic(target, |p| write_sofa_now(p, bp, meta))
}

fn write_sofa_now(path: &Path, bp: &Beampattern, meta: &SofaMetadata) -> Result<()> {
    let (nf, nd) = (bp.frequencies_hz.len(), bp.directions_rad.len());
    let f = create_for_writing(path)?;
    let root = f.id();
    let now = utc_now();
    for (k, v) in [
        ("Conventions", "SOFA"),
        ("Version", "2.1"),
        ("SOFAConventions", "FreeFieldDirectivityTF"),
        ("SOFAConventionsVersion", "1.1"),
        ("DataType", "TF"),
        ("RoomType", "free field"),
        ("Title", meta.title.as_str()),
        ("DateCreated", now.as_str()),
        ("DateModified", now.as_str()),
        ("APIName", "pinna acoustics::sofa"),
        ("APIVersion", env!("CARGO_PKG_VERSION")),
        ("AuthorContact", meta.author_contact.as_str()),
        ("Organization", meta.organization.as_str()),
        ("License", meta.license.as_str()),
        ("ApplicationName", "pinna"),
        ("ApplicationVersion", env!("CARGO_PKG_VERSION")),
        ("Comment", meta.comment.as_str()),
        ("DatabaseName", meta.database_name.as_str()),
        ("SourceType", meta.source_type.as_str()),
        ("SourceManufacturer", meta.source_manufacturer.as_str()),
    ] {
        write_str_attr(path, root, k, v)?;
    }
    // Dimension scales without variables.
    let placeholder = |name: &str, len: usize| -> Result<hdf5::Dataset> {
        let ds = f
            .new_dataset::<f32>()
            .shape([len])
            .create(name)
            .map_err(|e| h5err(path, &format!("creating dimension {name}"), e))?;
        ds.write_raw(&vec![0f32; len])
            .map_err(|e| h5err(path, &format!("writing dimension {name}"), e))?;
        set_scale(
            path,
            &ds,
            &format!("This is a netCDF dimension but not a netCDF variable.{len:>10}"),
        )?;
        Ok(ds)
    };
    let dim_m = placeholder("M", 1)?;
    let dim_r = placeholder("R", nd)?;
    let dim_c = placeholder("C", 3)?;
    let dim_i = placeholder("I", 1)?;
    let dim_e = placeholder("E", 1)?;
    // N is a coordinate variable and its own dimension scale.
    let dim_n = dataset(path, &f, "N", &[nf], &bp.frequencies_hz)?;
    set_scale(path, &dim_n, "N")?;
    write_str_attr(path, dim_n.id(), "LongName", "frequency")?;
    write_str_attr(path, dim_n.id(), "Units", "hertz")?;

    let ic = |name: &str, v: [f64; 3], ty: Option<&str>, reference: bool| -> Result<()> {
        let ds = dataset(path, &f, name, &[1, 3], &v)?;
        attach(path, &ds, &[&dim_i, &dim_c])?;
        if let Some(t) = ty {
            write_str_attr(path, ds.id(), "Type", t)?;
            write_str_attr(path, ds.id(), "Units", "metre")?;
        }
        if reference {
            write_str_attr(
                path,
                ds.id(),
                "Reference",
                "the radiating ear's frame (origin)",
            )?;
        }
        Ok(())
    };
    ic(
        "ListenerPosition",
        [0.0, 0.0, 0.0],
        Some("cartesian"),
        false,
    )?;
    ic("ListenerView", [1.0, 0.0, 0.0], Some("cartesian"), false)?;
    ic("ListenerUp", [0.0, 0.0, 1.0], None, false)?;
    ic("SourcePosition", [0.0, 0.0, 0.0], Some("cartesian"), true)?;
    ic("SourceView", [1.0, 0.0, 0.0], Some("cartesian"), true)?;
    ic("SourceUp", [0.0, 0.0, 1.0], None, true)?;

    let rp: Vec<f64> = bp
        .directions_rad
        .iter()
        .flat_map(|d| [d[0].to_degrees(), d[1].to_degrees(), 1.0])
        .collect();
    let ds = dataset(path, &f, "ReceiverPosition", &[nd, 3], &rp)?;
    attach(path, &ds, &[&dim_r, &dim_c])?;
    write_str_attr(path, ds.id(), "Type", "spherical")?;
    write_str_attr(path, ds.id(), "Units", "degree, degree, metre")?;

    let ds = dataset(path, &f, "EmitterPosition", &[1, 3], &bp.source_m)?;
    attach(path, &ds, &[&dim_e, &dim_c])?;
    write_str_attr(path, ds.id(), "Type", "cartesian")?;
    write_str_attr(path, ds.id(), "Units", "metre")?;

    // Data [M × R × N]: element (0, r, f) = values[f * nd + r].
    let mut re = vec![0.0; nd * nf];
    let mut im = vec![0.0; nd * nf];
    for fi in 0..nf {
        for r in 0..nd {
            let v = bp.values[fi * nd + r];
            re[r * nf + fi] = v.re;
            im[r * nf + fi] = v.im;
        }
    }
    for (name, data) in [("Data.Real", &re), ("Data.Imag", &im)] {
        let ds = dataset(path, &f, name, &[1, nd, nf], data)?;
        attach(path, &ds, &[&dim_m, &dim_r, &dim_n])?;
    }
    f.close().map_err(|e| h5err(path, "closing the file", e))?;
    Ok(())
}

/// Reads a SOFA FreeFieldDirectivityTF file (this module's or sofar's) into a
/// [`Beampattern`]; only the first measurement (M index 0) is read. No dataset larger
/// than `budget_bytes` (as float64) is read: see [`read_f64`].
pub fn read_sofa(path: &Path, budget_bytes: u64) -> Result<Beampattern> {
    let fmt = |field: &str, problem: String| SofaError::Format {
        path: path.to_path_buf(),
        field: field.into(),
        problem,
    };
    let f = open_for_reading(path)?;
    let conv = read_str_attr(&f, "SOFAConventions").unwrap_or_default();
    if conv != "FreeFieldDirectivityTF" {
        return Err(fmt(
            "GLOBAL:SOFAConventions",
            format!("is '{conv}'; expected 'FreeFieldDirectivityTF'"),
        ));
    }
    let (freqs, _) = read_f64(path, &f, "N", budget_bytes)?;
    let (rp, rshape) = read_f64(path, &f, "ReceiverPosition", budget_bytes)?;
    if rshape.len() != 2 || rshape[1] != 3 {
        return Err(fmt(
            "ReceiverPosition",
            format!("shape {rshape:?}; expected [R, 3]"),
        ));
    }
    let nd = rshape[0];
    let nf = freqs.len();
    let rds = f
        .dataset("ReceiverPosition")
        .map_err(|e| h5err(path, "opening ReceiverPosition", e))?;
    let ty = read_str_attr(&rds, "Type").unwrap_or_else(|| "spherical".into());
    let directions_rad: Vec<[f64; 2]> = match ty.as_str() {
        "spherical" => {
            let units =
                read_str_attr(&rds, "Units").unwrap_or_else(|| "degree, degree, metre".into());
            let deg = units.starts_with("degree");
            rp.chunks(3)
                .map(|c| {
                    if deg {
                        [c[0].to_radians(), c[1].to_radians()]
                    } else {
                        [c[0], c[1]]
                    }
                })
                .collect()
        }
        "cartesian" => rp
            .chunks(3)
            .map(|c| {
                [
                    c[1].atan2(c[0]),
                    (c[2] / (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()).asin(),
                ]
            })
            .collect(),
        other => {
            return Err(fmt(
                "ReceiverPosition:Type",
                format!("is '{other}'; expected spherical or cartesian"),
            ))
        }
    };
    let (re, shape) = read_f64(path, &f, "Data.Real", budget_bytes)?;
    let (im, ishape) = read_f64(path, &f, "Data.Imag", budget_bytes)?;
    if shape.len() != 3 || shape[1] != nd || shape[2] != nf || ishape != shape {
        return Err(fmt(
            "Data.Real/Data.Imag",
            format!("shapes {shape:?} / {ishape:?}; expected [M, {nd}, {nf}] (M, R = ReceiverPosition rows, N = frequencies)"),
        ));
    }
    let mut values = vec![Complex64::new(0.0, 0.0); nd * nf];
    for r in 0..nd {
        for fi in 0..nf {
            values[fi * nd + r] = Complex64::new(re[r * nf + fi], im[r * nf + fi]);
        }
    }
    let source_m = match read_f64(path, &f, "EmitterPosition", budget_bytes) {
        Ok((v, _)) if v.len() >= 3 => [v[0], v[1], v[2]],
        _ => [0.0; 3],
    };
    let bp = Beampattern {
        frequencies_hz: freqs,
        directions_rad,
        values,
        source_m,
    };
    check(&bp).map_err(|e| fmt("data", e.to_string()))?;
    Ok(bp)
}

/// Current UTC time as "YYYY-MM-DD HH:MM:SS" (SOFA's date format), from the system clock.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    fn sample() -> Beampattern {
        let dirs: Vec<[f64; 2]> = (0..36)
            .flat_map(|i| {
                (0..18).map(move |j| {
                    [
                        (-175.0 + 10.0 * i as f64).to_radians(),
                        (-85.0 + 10.0 * j as f64).to_radians(),
                    ]
                })
            })
            .collect();
        let freqs = vec![60e3, 65e3, 70e3, 75e3, 80e3];
        let values = (0..freqs.len() * dirs.len())
            .map(|k| Complex64::new((k as f64 * 0.37).sin(), (k as f64 * 0.11).cos() * 0.5))
            .collect();
        Beampattern {
            frequencies_hz: freqs,
            directions_rad: dirs,
            values,
            source_m: [0.001, -0.002, 0.0035],
        }
    }

    /// A fresh temporary folder, removed when the guard is dropped.
    fn tmpdir(tag: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("pinna-sofa-{tag}-"))
            .tempdir()
            .unwrap()
    }

    fn sofar_available() -> bool {
        match Command::new("python3")
            .args(["-c", "import sofar"])
            .output()
        {
            Ok(o) if o.status.success() => true,
            _ => {
                let msg = "python3 with sofar is not available (scripts/setup.sh installs it)";
                // Under CI a missing peer fails instead of skipping (issue 18).
                if std::env::var("CI").is_ok_and(|v| v == "true") {
                    panic!("CI=true but {msg}");
                }
                eprintln!("SKIPPED the sofar check: {msg}");
                false
            }
        }
    }

    #[test]
    fn sofa_round_trip_is_exact() {
        let bp = sample();
        let p_dir = tmpdir("rt");
        let p = p_dir.path().join("bp.sofa");
        write_sofa(&p, &bp, &SofaMetadata::default()).unwrap();
        let back = read_sofa(&p, u64::MAX).unwrap();
        assert_eq!(back.frequencies_hz, bp.frequencies_hz);
        assert_eq!(back.values, bp.values);
        assert_eq!(back.source_m, bp.source_m);
        for (a, b) in back.directions_rad.iter().zip(&bp.directions_rad) {
            assert!((a[0] - b[0]).abs() < 1e-15 && (a[1] - b[1]).abs() < 1e-15);
        }
    }

    #[test]
    fn hdf5_round_trip_is_exact() {
        let bp = sample();
        let p_dir = tmpdir("h5");
        let p = p_dir.path().join("bp.h5");
        write_hdf5(&p, &bp).unwrap();
        assert_eq!(read_hdf5(&p, u64::MAX).unwrap(), bp);
        // A SOFA file is not the plain layout: a clear error naming the dataset.
        let s_dir = tmpdir("h5b");
        let s = s_dir.path().join("bp.sofa");
        write_sofa(&s, &bp, &SofaMetadata::default()).unwrap();
        let e = read_hdf5(&s, u64::MAX).unwrap_err().to_string();
        assert!(e.contains("frequencies_hz: missing"), "{e}");
    }

    #[test]
    fn bad_beampattern_leaves_no_file() {
        let mut bp = sample();
        bp.values.pop();
        let p_dir = tmpdir("bad");
        let p = p_dir.path().join("bp.sofa");
        let e = write_sofa(&p, &bp, &SofaMetadata::default()).unwrap_err();
        assert!(
            e.to_string().contains("expected frequencies × directions"),
            "{e}"
        );
        assert!(!p.exists());
        let e = read_sofa(&tmpdir("bad").path().join("missing.sofa"), u64::MAX).unwrap_err();
        assert!(e.to_string().contains("missing.sofa"), "{e}");
    }

    #[test]
    fn sofar_verifies_and_reads_our_file_and_we_read_sofars() {
        if !sofar_available() {
            return;
        }
        let bp = sample();
        let dir = tmpdir("sofar");
        let p = dir.path().join("ours.sofa");
        write_sofa(&p, &bp, &SofaMetadata::default()).unwrap();
        // sofar reads with verify=True and must see the same numbers.
        let script = format!(
            r#"
import sofar, numpy as np, warnings, sys
warnings.simplefilter("error")
s = sofar.read_sofa(r"{p}", verify=True, verbose=False)
assert s.GLOBAL_SOFAConventions == "FreeFieldDirectivityTF", s.GLOBAL_SOFAConventions
d = s.Data_Real + 1j * s.Data_Imag
assert d.shape == (1, {nd}, {nf}), d.shape
print(repr(float(d[0, 7, 2].real)), repr(float(d[0, 7, 2].imag)), repr(float(s.ReceiverPosition[7, 0])), repr(float(s.N[4])))
# and sofar writes one that we must read
s.Data_Real[0, 3, 1] = 0.25
sofar.write_sofa(r"{q}", s)
"#,
            p = p.display(),
            q = dir.path().join("sofar.sofa").display(),
            nd = bp.directions_rad.len(),
            nf = bp.frequencies_hz.len()
        );
        let out = Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "sofar rejected the file:\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let txt = String::from_utf8_lossy(&out.stdout);
        let nums: Vec<f64> = txt.split_whitespace().map(|t| t.parse().unwrap()).collect();
        let v = bp.values[2 * bp.directions_rad.len() + 7];
        assert_eq!(nums[0], v.re);
        assert_eq!(nums[1], v.im);
        assert!((nums[2] - bp.directions_rad[7][0].to_degrees()).abs() < 1e-12);
        assert_eq!(nums[3], 80e3);
        let theirs = read_sofa(&dir.path().join("sofar.sofa"), u64::MAX).unwrap();
        assert_eq!(theirs.values[bp.directions_rad.len() + 3].re, 0.25);
        assert_eq!(theirs.source_m, bp.source_m);
    }
}
