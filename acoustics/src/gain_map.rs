//! Equirectangular gain maps of a beampattern as OpenEXR images (32-bit float), one per
//! frequency, for image tools (tev, GIMP, Blender, ParaView's image reader).
//!
//! The beampattern's directions must form a full azimuth × elevation lattice (as
//! `pinna beampattern` writes them). Pixel column `x` is the x-th azimuth in increasing
//! order (−180° at the left), row `y` the y-th elevation from the **top** (+90° first),
//! so the image is a map of the sphere seen from outside with up at the top. Channels:
//!
//! * `Y`: `|u∞| / max |u∞|` at that frequency (linear amplitude, 0…1: what a viewer
//!   shows as brightness);
//! * `gain_db`: `20 log10` of the same (≤ 0 dB; −∞ where u∞ = 0 is written as −400).
//!
//! Each file is written to a temporary name and renamed into place.

use crate::beampattern::Beampattern;
use crate::sofa::{Result, SofaError};
use exr::prelude::*;
use std::path::{Path, PathBuf};

/// The azimuth and elevation values (radians, increasing) of a lattice of directions,
/// and for every (elevation, azimuth) pair the index of its direction.
fn lattice(directions: &[[f64; 2]]) -> Result<(Vec<f64>, Vec<f64>, Vec<usize>)> {
    let key = |v: f64| (v * 1e9).round() as i64;
    let mut az: Vec<i64> = directions.iter().map(|d| key(d[0])).collect();
    let mut el: Vec<i64> = directions.iter().map(|d| key(d[1])).collect();
    az.sort_unstable();
    az.dedup();
    el.sort_unstable();
    el.dedup();
    if az.len() * el.len() != directions.len() || directions.is_empty() {
        return Err(SofaError::NotALattice {
            directions: directions.len(),
            azimuths: az.len(),
            elevations: el.len(),
        });
    }
    let mut index = vec![usize::MAX; directions.len()];
    for (i, d) in directions.iter().enumerate() {
        let a = az.binary_search(&key(d[0])).expect("present");
        let e = el.binary_search(&key(d[1])).expect("present");
        let slot = &mut index[e * az.len() + a];
        if *slot != usize::MAX {
            return Err(SofaError::RepeatedDirection {
                index: i,
                azimuth_rad: d[0],
                elevation_rad: d[1],
            });
        }
        *slot = i;
    }
    let to_rad = |v: &i64| *v as f64 * 1e-9;
    Ok((
        az.iter().map(to_rad).collect(),
        el.iter().map(to_rad).collect(),
        index,
    ))
}

/// Writes `<dir>/<stem>_<frequency in Hz>Hz.exr` for every frequency of `bp`; returns
/// the paths.
pub fn write_gain_maps(dir: &Path, stem: &str, bp: &Beampattern) -> Result<Vec<PathBuf>> {
    let (az, el, index) = lattice(&bp.directions_rad)?;
    let (width, height) = (az.len(), el.len());
    std::fs::create_dir_all(dir).map_err(|source| SofaError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths = Vec::new();
    for (fi, f) in bp.frequencies_hz.iter().enumerate() {
        let values = bp.at_frequency(fi);
        let peak = values.iter().map(|v| v.norm()).fold(0.0f64, f64::max);
        if !(peak > 0.0 && peak.is_finite()) {
            return Err(SofaError::NoPeak { hz: *f, peak });
        }
        let gain = |x: usize, y: usize| values[index[(height - 1 - y) * width + x]].norm() / peak;
        let path = dir.join(format!("{stem}_{:.0}Hz.exr", f));
        pinna_util::write_atomic(&path, |tmp| {
            let pixels = SpecificChannels::build()
                .with_channel("Y")
                .with_channel("gain_db")
                .with_pixel_fn(|p: Vec2<usize>| {
                    let g = gain(p.0, p.1);
                    let db = if g > 0.0 { 20.0 * g.log10() } else { -400.0 };
                    (g as f32, db as f32)
                });
            Image::from_channels((width, height), pixels)
                .write()
                .to_file(tmp)
                .map_err(|e| SofaError::Hdf5 {
                    path: path.clone(),
                    action: "writing the OpenEXR gain map".into(),
                    source: e.into(),
                })
        })?;
        paths.push(path);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_complex::Complex64;

    /// A beampattern on a shuffled 8 × 5 lattice whose amplitude encodes the direction.
    fn pattern() -> Beampattern {
        let mut dirs = Vec::new();
        for ie in 0..5 {
            for ia in 0..8 {
                dirs.push([
                    (-180.0 + 45.0 * ia as f64).to_radians(),
                    (-90.0 + 45.0 * ie as f64).to_radians(),
                ]);
            }
        }
        dirs.reverse();
        let amp = |d: &[f64; 2]| 2.0 + d[0].to_degrees() / 1000.0 + d[1].to_degrees() / 100.0;
        let mut values: Vec<Complex64> = dirs
            .iter()
            .map(|d| Complex64::from_polar(amp(d), 0.3))
            .collect();
        values.extend(dirs.iter().map(|d| Complex64::new(0.0, 2.0 * amp(d))));
        Beampattern {
            frequencies_hz: vec![60e3, 80e3],
            directions_rad: dirs,
            values,
            source_m: [0.0; 3],
        }
    }

    #[test]
    fn gain_maps_round_trip_with_up_at_the_top() {
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-exr-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("exr");
        let bp = pattern();
        let paths = write_gain_maps(&dir, "bp", &bp).unwrap();
        assert_eq!(paths.len(), 2);
        assert!(paths[1].ends_with("bp_80000Hz.exr"));
        let bytes = std::fs::read(&paths[0]).unwrap();
        assert_eq!(
            &bytes[..4],
            &[0x76, 0x2f, 0x31, 0x01],
            "OpenEXR magic number"
        );
        let image = read_all_flat_layers_from_file(&paths[0]).unwrap();
        let layer = &image.layer_data[0];
        assert_eq!((layer.size.0, layer.size.1), (8, 5));
        let channel = |name: &str| {
            layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name == *name)
                .unwrap_or_else(|| panic!("channel {name}"))
                .sample_data
                .values_as_f32()
                .collect::<Vec<f32>>()
        };
        let (y, db) = (channel("Y"), channel("gain_db"));
        // amplitude 2 + az/1000 + el/100 (degrees): peak 2 + 0.135 + 0.9 at az 135°, el 90°
        let peak = 2.0 + 0.135 + 0.9;
        for row in 0..5 {
            for col in 0..8 {
                let (az, el) = (-180.0 + 45.0 * col as f64, 90.0 - 45.0 * row as f64);
                let want = (2.0 + az / 1000.0 + el / 100.0) / peak;
                let got = y[row * 8 + col] as f64;
                assert!(
                    (got - want).abs() < 1e-6,
                    "row {row} col {col}: {got} vs {want}"
                );
                assert!((db[row * 8 + col] as f64 - 20.0 * want.log10()).abs() < 1e-4);
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_scattered_direction_set_is_refused() {
        let mut bp = pattern();
        bp.directions_rad[3][0] += 0.01;
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-exr-bad-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("exr-bad");
        let err = write_gain_maps(&dir, "bp", &bp).unwrap_err();
        assert!(err.to_string().contains("lattice"), "{err}");
        assert!(!dir.join("bp_60000Hz.exr").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
