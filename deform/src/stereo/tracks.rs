//! Landmark tracks from the lab's digitising tools, turned into the rows of an
//! observations file (frame, landmark name, left pixel, right pixel).
//!
//! | input | format | frames | dropped (counted per name) |
//! | --- | --- | --- | --- |
//! | `frame,id,xl,yl,xr,yr` CSV | pinna's own ([`super::pixels`]) | the `frame` column | none |
//! | DLTdv / Argus `*xypts.csv` | one row per frame, columns `<point>_cam<c>_X`, `_Y` (also `<point>_cam_<c>_x`); `NaN` or empty where not digitised | row − 1 (DLTdv's frame 1 is frame 0) | a point digitised in one camera only |
//! | DeepLabCut folder | a CSV per camera with DLC's header rows `scorer`, (`individuals`,) `bodyparts`, `coords` (x, y, likelihood); camera k is the k-th in name order (camera 1 of the DLT file first) | the index column | likelihood below the threshold (in either camera), or missing in one camera |
//!
//! A DeepLabCut folder may hold `tracks.json`:
//! `{"cameras": ["cam1DLC….csv", "cam2DLC….csv"], "likelihood_min": 0.9}` (both
//! optional; `cameras` lists the camera files in camera order; the default threshold is
//! 0.6, DeepLabCut's own `pcutoff` default).
//!
//! A rig of more than two cameras: a [`CameraPair`] picks the two that triangulate (the
//! same numbers as the DLT file's columns); the other cameras are listed as not used.
//! Pixel coordinates are passed on unchanged: they must be in the convention of the
//! calibration (see [`super::dlt`]).
//! The names (DLTdv's point names, DLC's body parts, `individual/bodypart` in
//! multi-animal files) are the observed ids of the correspondence table.

use super::pixels::{parse_frame_pixel_pairs, FramePixelPair, PixelPair};
use super::CameraPair;
use crate::error::{DeformError, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Default DeepLabCut likelihood threshold (DLC's `pcutoff` default).
pub const DEFAULT_LIKELIHOOD_MIN: f64 = 0.6;

/// Name of the optional settings file in a DeepLabCut folder.
pub const TRACKS_JSON: &str = "tracks.json";

/// Which tool wrote the tracks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum TrackFormat {
    /// `frame,id,xl,yl,xr,yr`.
    Pinna,
    /// DLTdv / Argus `xypts.csv`.
    Dltdv,
    /// DeepLabCut CSVs, one per camera.
    DeepLabCut,
}

/// Points of one name left out, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Dropped {
    /// The point's name.
    pub name: String,
    /// How many frames lost it.
    pub count: usize,
    /// Why (e.g. "likelihood < 0.6 in camera 2").
    pub reason: String,
}

/// Observations read from any supported track format.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracks {
    /// The format found.
    pub format: TrackFormat,
    /// One row per point seen in both cameras, by frame then file order.
    pub rows: Vec<FramePixelPair>,
    /// What was left out, per name and reason.
    pub dropped: Vec<Dropped>,
}

impl Tracks {
    /// Total points dropped.
    pub fn dropped_total(&self) -> usize {
        self.dropped.iter().map(|d| d.count).sum()
    }
}

/// Settings of a DeepLabCut folder (`tracks.json`).
#[derive(Clone, Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DlcSettings {
    /// The camera files in camera order (names in the folder), at least two.
    #[serde(default)]
    pub cameras: Option<Vec<String>>,
    /// Lowest likelihood kept, in [0, 1].
    #[serde(default)]
    pub likelihood_min: Option<f64>,
}

/// Reads observations from a pinna CSV, a DLTdv `xypts.csv` or a DeepLabCut folder,
/// recognised by content (see the module doc).
pub fn read_observations(path: &Path) -> Result<Tracks> {
    read_observations_pair(path, CameraPair::default())
}

/// [`read_observations`] with the two cameras of `cameras` (DLTdv, DeepLabCut; pinna's
/// own CSV holds one pair, so only the default is accepted for it).
pub fn read_observations_pair(path: &Path, cameras: CameraPair) -> Result<Tracks> {
    if path.is_dir() {
        return read_deeplabcut_folder(path, cameras);
    }
    let text = crate::limits::read_text(path)?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let first = text
        .lines()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .unwrap_or("");
    let first_cell = first.split(',').next().unwrap_or("").trim().to_lowercase();
    if first_cell == "scorer" {
        return Err(DeformError::bad_file(
            path,
            "format",
            "a DeepLabCut file holds one camera; put both cameras' DLC CSVs in one folder \
             (left first in name order, or list them in tracks.json) and give the folder",
        ));
    }
    if first.split(',').any(|c| xypts_column(c).is_some()) {
        return parse_dltdv_xypts(text, path, cameras);
    }
    if !cameras.is_default() {
        return Err(DeformError::bad_file(
            path,
            "cameras",
            format!(
                "{cameras} asked for, but a frame,id,xl,yl,xr,yr file holds one camera pair: \
                 expected cameras 1 and 2, or a DLTdv xypts.csv / DeepLabCut folder"
            ),
        ));
    }
    Ok(Tracks {
        format: TrackFormat::Pinna,
        rows: parse_frame_pixel_pairs(text, path)?,
        dropped: Vec::new(),
    })
}

/// `(point, camera ≥ 1, is_y)` of a DLTdv column name: `pt1_cam1_X`, `beak_cam_2_y`.
fn xypts_column(name: &str) -> Option<(String, usize, bool)> {
    let n = name.trim().trim_matches('"');
    let lower = n.to_ascii_lowercase();
    let at = lower.rfind("_cam")?;
    let point = &n[..at];
    let rest = lower[at + 4..].trim_start_matches('_');
    let (digits, axis) = rest.split_once('_')?;
    let cam: usize = digits.parse().ok()?;
    let is_y = match axis {
        "x" => false,
        "y" => true,
        _ => return None,
    };
    if point.is_empty() || cam == 0 {
        return None;
    }
    Some((point.to_string(), cam, is_y))
}

fn parse_number(s: &str) -> Option<Option<f64>> {
    let s = s.trim().trim_matches('"');
    if s.is_empty() || s.eq_ignore_ascii_case("nan") {
        return Some(None);
    }
    s.parse::<f64>().ok().map(|v| v.is_finite().then_some(v))
}

/// What to do with DeepLabCut's HDF5 output, if the folder holds some: pandas writes it
/// as a PyTables table whose column names (the body parts) are pickled Python objects,
/// so it is not read here; DeepLabCut writes the same table as CSV on request.
fn deeplabcut_hdf5_hint(dir: &Path) -> String {
    let h5 = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("h5")))
                .count()
        })
        .unwrap_or(0);
    if h5 == 0 {
        return String::new();
    }
    format!(
        "; the folder holds {h5} .h5 file(s): DeepLabCut's HDF5 tracks are not read (their \
         column names are pickled); write CSVs with `deeplabcut.analyze_videos(..., \
         save_as_csv=True)` or `python3 -c \"import pandas, sys; \
         pandas.read_hdf(sys.argv[1]).to_csv(sys.argv[1][:-3] + '.csv')\" FILE.h5`"
    )
}

/// Parses a DLTdv `xypts.csv`, the columns of `cameras` (see the module doc).
pub fn parse_dltdv_xypts(text: &str, path: &Path, cameras: CameraPair) -> Result<Tracks> {
    let [cam_l, cam_r] = cameras.numbers();
    let records = pinna_util::csv::records(path, text).map_err(super::pixels::table_error)?;
    let mut lines = records.iter();
    let (_, header) = lines
        .next()
        .ok_or_else(|| DeformError::bad_file(path, "header", "empty file"))?;
    // point → [left x, left y, right x, right y] column indices.
    let mut points: Vec<(String, [Option<usize>; 4])> = Vec::new();
    let mut in_file = 0;
    for (col, name) in header.iter().enumerate() {
        let Some((point, cam, is_y)) = xypts_column(name) else {
            return Err(DeformError::bad_file(
                path,
                format!("header column {}", col + 1),
                format!(
                    "`{}` is not a DLTdv column name (expected <point>_cam<n>_X or _Y)",
                    name.trim()
                ),
            ));
        };
        in_file = in_file.max(cam);
        let i = match points.iter().position(|p| p.0 == point) {
            Some(i) => i,
            None => {
                points.push((point.clone(), [None; 4]));
                points.len() - 1
            }
        };
        let side = if cam == cam_l {
            Some(0)
        } else if cam == cam_r {
            Some(1)
        } else {
            None
        };
        if let Some(side) = side {
            points[i].1[2 * side + is_y as usize] = Some(col);
        }
    }
    if in_file < cameras.needs() {
        return Err(DeformError::bad_file(
            path,
            "header",
            format!(
                "{cameras} asked for, but the columns name {in_file} camera(s) (camera {} \
                 missing): expected <point>_cam<n>_X and _Y columns for both",
                cameras.needs()
            ),
        ));
    }
    for (name, cols) in &points {
        for (k, c) in cols.iter().enumerate() {
            if c.is_none() {
                let cam = [cam_l, cam_r][k / 2];
                return Err(DeformError::bad_file(
                    path,
                    "header",
                    format!(
                        "point `{name}` has no column {name}_cam{cam}_{} (camera {cam} missing); \
                         expected X and Y columns for {cameras} of every point",
                        if k % 2 == 0 { "X" } else { "Y" }
                    ),
                ));
            }
        }
    }
    let mut rows = Vec::new();
    let mut one_camera: BTreeMap<String, usize> = BTreeMap::new();
    for (frame, (lineno, fields)) in lines.enumerate() {
        for (name, cols) in &points {
            let mut v = [None; 4];
            for k in 0..4 {
                let c = cols[k].unwrap_or(0);
                let s = fields.get(c).ok_or_else(|| {
                    DeformError::bad_file(
                        path,
                        format!("line {lineno}"),
                        format!("{} fields, expected {}", fields.len(), header.len()),
                    )
                })?;
                v[k] = parse_number(s).ok_or_else(|| {
                    DeformError::bad_file(
                        path,
                        format!("line {lineno}, column {}", c + 1),
                        format!("`{s}` is not a number or NaN (point {name})"),
                    )
                })?;
            }
            match v {
                [Some(xl), Some(yl), Some(xr), Some(yr)] => rows.push(FramePixelPair {
                    frame,
                    pair: PixelPair {
                        id: name.clone(),
                        left: [xl, yl],
                        right: [xr, yr],
                    },
                }),
                [None, None, None, None] => {}
                _ => *one_camera.entry(name.clone()).or_default() += 1,
            }
        }
    }
    let mut dropped: Vec<Dropped> = one_camera
        .into_iter()
        .map(|(name, count)| Dropped {
            name,
            count,
            reason: "digitised in one camera only".into(),
        })
        .collect();
    let unused: Vec<String> = (1..=in_file)
        .filter(|c| *c != cam_l && *c != cam_r)
        .map(|c| c.to_string())
        .collect();
    if !unused.is_empty() {
        dropped.push(Dropped {
            name: format!("camera(s) {}", unused.join(", ")),
            count: 0,
            reason: format!("not used: pinna triangulates {cameras}"),
        });
    }
    Ok(Tracks {
        format: TrackFormat::Dltdv,
        rows,
        dropped,
    })
}

/// One DeepLabCut camera file: frame → name → (x, y, likelihood).
type DlcCamera = BTreeMap<usize, BTreeMap<String, (Option<f64>, Option<f64>, Option<f64>)>>;

/// Parses one DeepLabCut CSV (`scorer`, optional `individuals`, `bodyparts`, `coords`
/// header rows; index column = frame). Returns the names in column order too.
pub fn parse_deeplabcut_csv(text: &str, path: &Path) -> Result<(Vec<String>, DlcCamera)> {
    let lines = pinna_util::csv::records(path, text).map_err(super::pixels::table_error)?;
    let cell0 = |l: &[String]| l.first().map(|c| c.to_lowercase()).unwrap_or_default();
    let find = |name: &str| lines.iter().take(4).position(|(_, l)| cell0(l) == name);
    let (Some(_), Some(b), Some(c)) = (find("scorer"), find("bodyparts"), find("coords")) else {
        return Err(DeformError::bad_file(
            path,
            "header",
            "expected DeepLabCut's header rows `scorer`, `bodyparts`, `coords` (and `individuals` in multi-animal files)",
        ));
    };
    let parts = &lines[b].1;
    let coords = &lines[c].1;
    let individuals = find("individuals").map(|i| &lines[i].1);
    let mut names: Vec<String> = Vec::new();
    // column → (name, 0 x / 1 y / 2 likelihood)
    let mut cols: Vec<(usize, String, usize)> = Vec::new();
    for k in 1..coords.len() {
        let which = match coords[k].to_lowercase().as_str() {
            "x" => 0,
            "y" => 1,
            "likelihood" => 2,
            other => {
                return Err(DeformError::bad_file(
                    path,
                    format!("coords, column {}", k + 1),
                    format!("`{other}`: expected x, y or likelihood"),
                ))
            }
        };
        let part = parts.get(k).cloned().unwrap_or_default();
        let name = match &individuals {
            Some(ind) => format!("{}/{part}", ind.get(k).cloned().unwrap_or_default()),
            None => part,
        };
        if !names.contains(&name) {
            names.push(name.clone());
        }
        cols.push((k, name, which));
    }
    for n in &names {
        let has: Vec<usize> = cols.iter().filter(|c| &c.1 == n).map(|c| c.2).collect();
        if !(has.contains(&0) && has.contains(&1) && has.contains(&2)) {
            return Err(DeformError::bad_file(
                path,
                "coords",
                format!("body part `{n}` lacks one of x, y, likelihood"),
            ));
        }
    }
    let start = b.max(c) + 1;
    let mut out: DlcCamera = BTreeMap::new();
    for (lineno, f) in &lines[start..] {
        let idx = f.first().map_or("", String::as_str);
        let frame: usize = idx.parse().map_err(|_| {
            DeformError::bad_file(
                path,
                format!("line {lineno}, index"),
                format!(
                    "`{idx}` is not a frame number (expected an analysed video's CSV, not labelled training frames)"
                ),
            )
        })?;
        let row = out.entry(frame).or_default();
        for (k, name, which) in &cols {
            let s = f.get(*k).map_or("", String::as_str);
            let v = parse_number(s).ok_or_else(|| {
                DeformError::bad_file(
                    path,
                    format!("line {lineno}, column {}", k + 1),
                    format!("`{s}` is not a number (body part {name})"),
                )
            })?;
            let e = row.entry(name.clone()).or_insert((None, None, None));
            match which {
                0 => e.0 = v,
                1 => e.1 = v,
                _ => e.2 = v,
            }
        }
    }
    Ok((names, out))
}

/// Reads a DeepLabCut folder: a CSV per camera, the two of `cameras` triangulate (see
/// the module doc).
pub fn read_deeplabcut_folder(dir: &Path, cameras: CameraPair) -> Result<Tracks> {
    let settings_path = dir.join(TRACKS_JSON);
    let settings: DlcSettings = if settings_path.exists() {
        let text = crate::limits::read_text(&settings_path)?;
        serde_json::from_str(&text).map_err(|e| {
            DeformError::library(
                &settings_path,
                "settings",
                "expected {\"cameras\": [left.csv, right.csv], \"likelihood_min\": 0.6}",
                e,
            )
        })?
    } else {
        DlcSettings::default()
    };
    let like = settings.likelihood_min.unwrap_or(DEFAULT_LIKELIHOOD_MIN);
    if !(0.0..=1.0).contains(&like) {
        return Err(DeformError::bad_file(
            &settings_path,
            "likelihood_min",
            format!("{like}: expected a likelihood in [0, 1] (not a percentage)"),
        ));
    }
    let all: Vec<PathBuf> = match &settings.cameras {
        Some(c) => c.iter().map(|n| dir.join(n)).collect(),
        None => {
            let mut f: Vec<PathBuf> = std::fs::read_dir(dir)
                .map_err(|e| DeformError::io(dir, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
                })
                .collect();
            f.sort();
            f
        }
    };
    let need = cameras.needs().max(2);
    if all.len() < need {
        return Err(match settings.cameras {
            Some(_) => DeformError::bad_file(
                &settings_path,
                "cameras",
                format!(
                    "{} camera file(s) listed; expected at least {need} for {cameras}",
                    all.len()
                ),
            ),
            None => DeformError::bad_file(
                dir,
                "cameras",
                format!(
                    "{} CSV files in the folder; expected a DeepLabCut CSV per camera, at least \
                     {need} for {cameras} (or name them in {TRACKS_JSON}: {{\"cameras\": \
                     [cam1.csv, cam2.csv, …]}}){}",
                    all.len(),
                    deeplabcut_hdf5_hint(dir)
                ),
            ),
        });
    }
    let [il, ir] = cameras.indices();
    let files = [all[il].clone(), all[ir].clone()];
    let mut cams = Vec::new();
    for f in &files {
        let text = crate::limits::read_text(f)?;
        cams.push(parse_deeplabcut_csv(&text, f)?);
    }
    let (names_l, left) = &cams[0];
    let (names_r, right) = &cams[1];
    for n in names_l {
        if !names_r.contains(n) {
            return Err(DeformError::bad_file(
                &files[1],
                "bodyparts",
                format!(
                    "no body part `{n}`, which {} has: expected the same body parts in both cameras",
                    files[0].display()
                ),
            ));
        }
    }
    // The other cameras' files must still be DeepLabCut files (a stray CSV is refused).
    for (k, f) in all.iter().enumerate() {
        if k != il && k != ir {
            parse_deeplabcut_csv(&crate::limits::read_text(f)?, f)?;
        }
    }
    let mut rows = Vec::new();
    let mut dropped: BTreeMap<(String, String), usize> = BTreeMap::new();
    let frames: std::collections::BTreeSet<usize> =
        left.keys().chain(right.keys()).copied().collect();
    for frame in frames {
        for name in names_l {
            let get = |cam: &DlcCamera| {
                cam.get(&frame)
                    .and_then(|r| r.get(name))
                    .copied()
                    .unwrap_or((None, None, None))
            };
            let (l, r) = (get(left), get(right));
            let absent =
                |(x, y, _): (Option<f64>, Option<f64>, Option<f64>)| x.is_none() || y.is_none();
            if absent(l) && absent(r) {
                // Not tracked in either camera (as an undigitised DLTdv point): no row.
                continue;
            }
            let mut why = Vec::new();
            for (c, (x, y, p)) in [(il + 1, l), (ir + 1, r)] {
                match (x, y, p) {
                    (Some(_), Some(_), Some(p)) if p >= like => {}
                    (Some(_), Some(_), Some(_)) => {
                        why.push(format!("likelihood < {like} in camera {c}"))
                    }
                    _ => why.push(format!("missing in camera {c}")),
                }
            }
            if why.is_empty() {
                rows.push(FramePixelPair {
                    frame,
                    pair: PixelPair {
                        id: name.clone(),
                        left: [l.0.unwrap_or(0.0), l.1.unwrap_or(0.0)],
                        right: [r.0.unwrap_or(0.0), r.1.unwrap_or(0.0)],
                    },
                });
            } else {
                *dropped.entry((name.clone(), why.join(", "))).or_default() += 1;
            }
        }
    }
    let mut dropped: Vec<Dropped> = dropped
        .into_iter()
        .map(|((name, reason), count)| Dropped {
            name,
            count,
            reason,
        })
        .collect();
    for (k, f) in all.iter().enumerate() {
        if k != il && k != ir {
            dropped.push(Dropped {
                name: format!("camera {} ({})", k + 1, f.display()),
                count: 0,
                reason: format!("not used: pinna triangulates {cameras}"),
            });
        }
    }
    Ok(Tracks {
        format: TrackFormat::DeepLabCut,
        rows,
        dropped,
    })
}
