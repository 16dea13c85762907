//! Solution files: a plain-HDF5 beampattern plus what its far field needs, so that new
//! directions cost no solve (`pinna beampattern --keep-farfield`, `pinna farfield`).
//!
//! **Why the far-field data, not u.** u∞ is a volume integral over the cutoff's
//! transition layer ([`crate::farfield`]); it needs u and ∇u·∇χ only at the quadrature
//! points there. Those, with the weights·∇χ and the lattice tables, are a
//! [`FarField`] — a shell a few cells thick instead of the whole grid, and nothing of
//! the boundary (staircase or cut cells: both paths end in the same
//! [`FarField::new`] on the grid's nodal solution), so the file does not depend on how
//! the solve was done.
//!
//! **Layout.** The file is a plain-HDF5 beampattern ([`crate::sofa::write_hdf5`]:
//! `frequencies_hz`, `directions_rad`, `values_re`, `values_im`, `source_m`) with one
//! more group:
//!
//! ```text
//! /farfield                       attributes format = "pinna-farfield-1",
//!                                 source_type (SOFA SourceType of the excitation)
//! /farfield/<i>                   frequency index i of /frequencies_hz (0, 1, …)
//!     frequency_hz   [1]    f64   Hz, equal to /frequencies_hz[i]
//!     k              [1]    f64   wavenumber, 1/m
//!     mirror         [2]    f64   (axis 0–2, plane coordinate m); only with a baffle
//!     lattice        [P, 3] u32   lattice index per point and axis: 2·cell + Gauss point
//!     lattice_x|y|z  [L_a]  f64   m, plane-wave table coordinate per lattice index
//!     point_x|y|z    [L_a]  f64   m, point coordinate per lattice index
//!     wgrad_chi      [P, 3] f64   m², quadrature weight × ∇χ
//!     u              [P, 2] f64   (re, im) of u at the point (the solution's unit)
//!     wgrad_u_chi    [P, 2] f64   (re, im) of weight × ∇u·∇χ, m × the solution's unit
//! ```
//!
//! Each dataset carries a `Units` attribute. P is the number of quadrature points, L_a
//! = 2 × cells of axis a. On disk 68 bytes per point, in memory
//! [`crate::farfield::FARFIELD_BYTES_PER_POINT`].
//!
//! **Reading back** ([`read_solution`]): every dataset's declared size is checked
//! against the caller's memory budget before it is read, and the in-memory far fields
//! (points rebuilt from the point tables) are counted against it as a whole; the parts
//! go through [`FarField::from_parts`], which checks lengths, indices and finiteness.
//! f64 and u32 round-trip HDF5 exactly, so a far field read back is bitwise the one
//! written: re-evaluating on the stored directions reproduces the stored values
//! bitwise (`eval_many` is deterministic for a given direction list, whatever the
//! number of threads).
//!
//! Written atomically (temporary file, then rename), as the other writers.

use crate::beampattern::Beampattern;
use crate::farfield::{FarField, FarFieldParts, FARFIELD_BYTES_PER_POINT};
use crate::sofa::{
    check, create_for_writing, dataset, h5err, open_for_reading, read_f64, read_hdf5,
    read_str_attr, write_hdf5_into, write_str_attr, Result, SofaError,
};
use num_complex::Complex64;
use std::path::Path;

/// Format tag of the `/farfield` group.
pub const FARFIELD_FORMAT: &str = "pinna-farfield-1";

/// A beampattern with the far-field data of each of its frequencies.
#[derive(Clone, Debug)]
pub struct Solution {
    /// The stored beampattern (its directions and values as solved).
    pub beampattern: Beampattern,
    /// One far field per frequency, in the order of `beampattern.frequencies_hz`.
    pub farfields: Vec<FarField>,
    /// SOFA `SourceType` text of the excitation (kept for SOFA output).
    pub source_type: String,
}

impl Solution {
    /// The beampattern on new directions (`[azimuth, elevation]`, radians), each
    /// frequency by [`FarField::eval_many`]; no solve.
    pub fn evaluate(&self, directions_rad: &[[f64; 2]]) -> Beampattern {
        let dirs: Vec<[f64; 3]> = directions_rad
            .iter()
            .map(|d| crate::farfield::direction(d[0], d[1]))
            .collect();
        let mut values = Vec::with_capacity(self.farfields.len() * dirs.len());
        for ff in &self.farfields {
            values.extend(ff.eval_many(&dirs));
        }
        Beampattern {
            frequencies_hz: self.beampattern.frequencies_hz.clone(),
            directions_rad: directions_rad.to_vec(),
            values,
            source_m: self.beampattern.source_m,
        }
    }
}

/// Writes `bp` and one far field per frequency (see the module doc).
pub fn write_solution(
    target: &Path,
    bp: &Beampattern,
    farfields: &[FarField],
    source_type: &str,
) -> Result<()> {
    check(bp)?;
    if farfields.len() != bp.frequencies_hz.len() {
        return Err(SofaError::FarFieldCount {
            farfields: farfields.len(),
            frequencies: bp.frequencies_hz.len(),
        });
    }
    pinna_util::write_atomic(target, |path| {
        let f = create_for_writing(path)?;
        write_hdf5_into(path, &f, bp)?;
        let g = f
            .create_group("farfield")
            .map_err(|e| h5err(path, "creating /farfield", e))?;
        write_str_attr(path, g.id(), "format", FARFIELD_FORMAT)?;
        write_str_attr(path, g.id(), "source_type", source_type)?;
        for (i, (ff, &freq)) in farfields.iter().zip(&bp.frequencies_hz).enumerate() {
            let gi = g
                .create_group(&i.to_string())
                .map_err(|e| h5err(path, &format!("creating /farfield/{i}"), e))?;
            write_one(path, &gi, ff, freq)?;
        }
        f.close().map_err(|e| h5err(path, "closing the file", e))
    })
}

fn write_one(path: &Path, g: &hdf5::Group, ff: &FarField, freq: f64) -> Result<()> {
    let with_units = |ds: hdf5::Dataset, units: &str| write_str_attr(path, ds.id(), "Units", units);
    with_units(dataset(path, g, "frequency_hz", &[1], &[freq])?, "hertz")?;
    with_units(dataset(path, g, "k", &[1], &[ff.k])?, "1/metre")?;
    if let Some((a, p)) = ff.mirror {
        with_units(
            dataset(path, g, "mirror", &[2], &[a as f64, p])?,
            "axis index, metre",
        )?;
    }
    let n = ff.len();
    let lat: Vec<u32> = ff.lattice.iter().flatten().copied().collect();
    let ds = g
        .new_dataset::<u32>()
        .shape([n, 3])
        .create("lattice")
        .map_err(|e| h5err(path, "creating lattice", e))?;
    ds.write_raw(&lat)
        .map_err(|e| h5err(path, "writing lattice", e))?;
    with_units(ds, "2 cell + Gauss point index per axis")?;
    for (a, axis) in ["x", "y", "z"].iter().enumerate() {
        let t = &ff.lattice_coords()[a];
        with_units(
            dataset(path, g, &format!("lattice_{axis}"), &[t.len()], t)?,
            "metre",
        )?;
        let t = &ff.point_coords()[a];
        with_units(
            dataset(path, g, &format!("point_{axis}"), &[t.len()], t)?,
            "metre",
        )?;
    }
    let wc: Vec<f64> = ff.wgrad_chi.iter().flatten().copied().collect();
    with_units(dataset(path, g, "wgrad_chi", &[n, 3], &wc)?, "metre^2")?;
    let c = |v: &[Complex64]| -> Vec<f64> { v.iter().flat_map(|z| [z.re, z.im]).collect() };
    with_units(
        dataset(path, g, "u", &[n, 2], &c(&ff.u))?,
        "re, im of the solution",
    )?;
    with_units(
        dataset(path, g, "wgrad_u_chi", &[n, 2], &c(&ff.wgrad_u_chi))?,
        "re, im of metre x the solution",
    )?;
    Ok(())
}

/// Reads a file of [`write_solution`]. Every dataset's size is checked against
/// `budget_bytes` before it is read, and the far fields' memory (P ×
/// [`FARFIELD_BYTES_PER_POINT`] each) is counted against it in total before any of
/// them is read. A beampattern file without `/farfield` is refused naming the group and
/// how to make one.
pub fn read_solution(path: &Path, budget_bytes: u64) -> Result<Solution> {
    let fmt = |field: String, problem: String| SofaError::Format {
        path: path.to_path_buf(),
        field,
        problem,
    };
    let beampattern = read_hdf5(path, budget_bytes)?;
    let f = open_for_reading(path)?;
    let g = f.group("farfield").map_err(|_| {
        fmt(
            "/farfield".into(),
            "missing: the file holds a beampattern but no far-field data to re-evaluate \
             (write it with `pinna beampattern --keep-farfield --out FILE.h5`)"
                .into(),
        )
    })?;
    let tag = read_str_attr(&g, "format").unwrap_or_default();
    if tag != FARFIELD_FORMAT {
        return Err(fmt(
            "/farfield:format".into(),
            format!("is '{tag}'; expected '{FARFIELD_FORMAT}'"),
        ));
    }
    let source_type = read_str_attr(&g, "source_type").unwrap_or_default();
    let nf = beampattern.frequencies_hz.len();
    // the far fields' memory, from the declared point counts, before reading any
    let mut total: u128 = 0;
    for i in 0..nf {
        let name = format!("/farfield/{i}/lattice");
        let ds = f.dataset(&name).map_err(|_| {
            fmt(
                name.clone(),
                format!("missing; expected one far field per frequency ({nf})"),
            )
        })?;
        let shape = ds.shape();
        if shape.len() != 2 || shape[1] != 3 {
            return Err(fmt(name, format!("shape {shape:?}; expected [P, 3]")));
        }
        total += shape[0] as u128 * u128::from(FARFIELD_BYTES_PER_POINT);
    }
    if total > u128::from(budget_bytes) {
        return Err(fmt(
            "/farfield".into(),
            format!(
                "declares far fields of {:.3e} bytes in memory, more than the memory budget of {:.3e} bytes (the file is corrupt, or give a smaller input)",
                total as f64, budget_bytes as f64
            ),
        ));
    }
    let mut farfields = Vec::with_capacity(nf);
    for (i, &freq) in beampattern.frequencies_hz.iter().enumerate() {
        let gi = f
            .group(&format!("farfield/{i}"))
            .map_err(|e| h5err(path, &format!("opening /farfield/{i}"), e))?;
        let field = |n: &str| format!("/farfield/{i}/{n}");
        let read = |n: &str| {
            read_f64(path, &gi, n, budget_bytes).map_err(|e| match e {
                SofaError::Format { problem, .. } => fmt(field(n), problem),
                e => e,
            })
        };
        let (fr, _) = read("frequency_hz")?;
        if fr.len() != 1 || fr[0] != freq {
            return Err(fmt(
                field("frequency_hz"),
                format!("is {fr:?}; expected [{freq}] (/frequencies_hz[{i}])"),
            ));
        }
        let (k, _) = read("k")?;
        if k.len() != 1 {
            return Err(fmt(field("k"), format!("{} values; expected 1", k.len())));
        }
        let mirror = if gi.link_exists("mirror") {
            let (m, _) = read("mirror")?;
            if m.len() != 2 || !(m[0] == 0.0 || m[0] == 1.0 || m[0] == 2.0) {
                return Err(fmt(
                    field("mirror"),
                    format!("is {m:?}; expected [axis 0, 1 or 2, coordinate]"),
                ));
            }
            Some((m[0] as usize, m[1]))
        } else {
            None
        };
        let ds = gi
            .dataset("lattice")
            .map_err(|e| h5err(path, &format!("opening {}", field("lattice")), e))?;
        let n = ds.shape()[0];
        let lat = ds.read_raw::<u32>().map_err(|e| {
            fmt(
                field("lattice"),
                format!("not readable as unsigned 32-bit integers: {e}"),
            )
        })?;
        let lattice: Vec<[u32; 3]> = lat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mut tables = [
            [Vec::new(), Vec::new(), Vec::new()],
            [Vec::new(), Vec::new(), Vec::new()],
        ];
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            tables[0][a] = read(&format!("lattice_{axis}"))?.0;
            tables[1][a] = read(&format!("point_{axis}"))?.0;
        }
        let per_point = |name: &str, cols: usize| -> Result<Vec<f64>> {
            let (v, shape) = read(name)?;
            if shape != [n, cols] {
                return Err(fmt(
                    field(name),
                    format!("shape {shape:?}; expected [{n}, {cols}] (P from lattice)"),
                ));
            }
            Ok(v)
        };
        let wc = per_point("wgrad_chi", 3)?;
        let complex = |v: Vec<f64>| -> Vec<Complex64> {
            v.chunks_exact(2)
                .map(|c| Complex64::new(c[0], c[1]))
                .collect()
        };
        let u = complex(per_point("u", 2)?);
        let wgu = complex(per_point("wgrad_u_chi", 2)?);
        let [lattice_coords, point_coords] = tables;
        let parts = FarFieldParts {
            k: k[0],
            mirror,
            lattice,
            lattice_coords,
            point_coords,
            wgrad_chi: wc.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            u,
            wgrad_u_chi: wgu,
        };
        let ff = FarField::from_parts(parts)
            .map_err(|e| fmt(format!("/farfield/{i}"), e.to_string()))?;
        farfields.push(ff);
    }
    Ok(Solution {
        beampattern,
        farfields,
        source_type,
    })
}
