//! NRRD volumes (<http://teem.sourceforge.net/nrrd/format.html>), the subset CT tools
//! write: `dimension: 3`, `type` uchar/uint8 or ushort/uint16, `encoding` raw or gzip,
//! `endian` little or big, data inline after the blank line that ends the header, or
//! in a `data file` next to a detached `.nhdr` header.
//!
//! Geometry: `spacings` (three equal values) or a diagonal `space directions`;
//! `space origin` (the centre of voxel 0 in NRRD's node-centred convention — converted
//! here to the corner, origin − h/2). Units from `space units` ("mm", "m", "um");
//! **without `space units` millimetres are assumed**, as 3D Slicer does.
//! Gray thresholds can be stored as key/value pairs `tissue_threshold:=…`,
//! `landmark_threshold:=…`; without them the values must be labels 0/1/2.

use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use crate::volume::{GrayThresholds, Volume};
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

read_with_default_budget!(
    "Reads an NRRD volume (sizes checked against the default [`MemoryBudget`])."
);

fn parse_vector(s: &str) -> Option<Vec<f64>> {
    let s = s.trim().trim_start_matches('(').trim_end_matches(')');
    s.split(',').map(|t| t.trim().parse::<f64>().ok()).collect()
}

/// [`read`] with an explicit memory budget: the header's `sizes` (values and labels),
/// the file and a detached `data file` (which must be a regular file) must fit in it
/// before anything is read; a gzip stream is never inflated beyond the declared size.
pub fn read_with_budget(
    path: &Path,
    thresholds: Option<GrayThresholds>,
    budget: MemoryBudget,
) -> Result<Volume> {
    let bytes = crate::limits::read_bytes(path, budget)?;
    let bad =
        |field: &str, problem: String| DeformError::bad_file(path, field.to_string(), problem);
    if !bytes.starts_with(b"NRRD000") {
        return Err(bad("magic", "file does not start with NRRD000x".into()));
    }
    // Header ends at the first empty line.
    let mut pos = 0;
    let mut fields: HashMap<String, String> = HashMap::new();
    let mut keys: HashMap<String, String> = HashMap::new();
    let mut first = true;
    let mut ended = false;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(bytes.len());
        let line = String::from_utf8_lossy(&bytes[pos..end])
            .trim_end_matches('\r')
            .to_string();
        pos = end + 1;
        if first {
            first = false;
            continue;
        }
        if line.is_empty() {
            ended = true;
            break;
        }
        if line.starts_with('#') {
            continue;
        }
        if let Some((k, v)) = line.split_once(":=") {
            keys.insert(k.trim().to_string(), v.trim().to_string());
        } else if let Some((k, v)) = line.split_once(':') {
            fields.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
        }
    }
    let field = |name: &str| fields.get(name).map(String::as_str);
    let dimension = field("dimension").ok_or_else(|| bad("dimension", "missing".into()))?;
    if dimension.trim() != "3" {
        return Err(bad("dimension", format!("expected 3, got {dimension}")));
    }
    let sizes: Vec<usize> = field("sizes")
        .ok_or_else(|| bad("sizes", "missing".into()))?
        .split_whitespace()
        .map(|s| s.parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad("sizes", "expected three positive integers".into()))?;
    if sizes.len() != 3 || sizes.contains(&0) {
        return Err(bad(
            "sizes",
            format!("expected three positive integers, got {sizes:?}"),
        ));
    }
    let ty = field("type")
        .ok_or_else(|| bad("type", "missing".into()))?
        .to_ascii_lowercase();
    let width = match ty.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => 1,
        "ushort" | "unsigned short" | "uint16" | "uint16_t" | "unsigned short int" => 2,
        other => {
            return Err(bad(
                "type",
                format!("expected uchar or ushort, got `{other}`"),
            ))
        }
    };
    let encoding = field("encoding")
        .ok_or_else(|| bad("encoding", "missing".into()))?
        .to_ascii_lowercase();
    let big = matches!(field("endian"), Some(e) if e.eq_ignore_ascii_case("big"));
    let unit = match field("space units") {
        None => 1e-3,
        Some(u) => {
            let first = u
                .split_whitespace()
                .next()
                .unwrap_or("")
                .trim_matches('"')
                .to_ascii_lowercase();
            match first.as_str() {
                "mm" => 1e-3,
                "m" => 1.0,
                "um" | "µm" | "micron" => 1e-6,
                other => {
                    return Err(bad(
                        "space units",
                        format!("expected mm, m or um, got `{other}`"),
                    ))
                }
            }
        }
    };
    let spacing: Vec<f64> = if let Some(s) = field("spacings") {
        s.split_whitespace()
            .map(|t| t.parse::<f64>().ok())
            .collect::<Option<_>>()
            .ok_or_else(|| bad("spacings", "expected three numbers".into()))?
    } else if let Some(d) = field("space directions") {
        let vecs: Vec<Vec<f64>> = d
            .split(')')
            .filter(|t| t.contains('('))
            .map(parse_vector)
            .collect::<Option<_>>()
            .ok_or_else(|| bad("space directions", "expected three vectors (a,b,c)".into()))?;
        if vecs.len() != 3 || vecs.iter().any(|v| v.len() != 3) {
            return Err(bad("space directions", "expected three 3-vectors".into()));
        }
        for (i, v) in vecs.iter().enumerate() {
            for (j, x) in v.iter().enumerate() {
                if i != j && *x != 0.0 {
                    return Err(bad(
                        "space directions",
                        "only axis-aligned (diagonal) directions are supported".into(),
                    ));
                }
            }
        }
        (0..3).map(|i| vecs[i][i].abs()).collect()
    } else {
        return Err(bad(
            "spacings",
            "missing (give `spacings` or `space directions`)".into(),
        ));
    };
    if spacing.len() != 3 || spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(bad(
            "spacings",
            format!("expected three positive numbers, got {spacing:?}"),
        ));
    }
    if (spacing[0] - spacing[1]).abs() > 1e-9 * spacing[0]
        || (spacing[0] - spacing[2]).abs() > 1e-9 * spacing[0]
    {
        return Err(bad(
            "spacings",
            format!("only isotropic voxels are supported, got {spacing:?}"),
        ));
    }
    let h = spacing[0] * unit;
    crate::limits::check_voxel_size(path, "spacings", h).map_err(|e| match e {
        DeformError::BadFile {
            path,
            field,
            problem,
        } => DeformError::BadFile {
            path,
            field,
            problem: format!(
                "{problem} (spacing {} in `space units` {})",
                spacing[0],
                field_unit(unit)
            ),
        },
        other => other,
    })?;
    let n = crate::limits::product(&sizes);
    budget.check(
        path,
        "sizes",
        &format!("sizes {sizes:?} ({n} voxels of {width} byte(s) plus labels)"),
        n,
        width as u128 + 1,
    )?;
    // Fits in memory, so in usize.
    let n = n as usize;
    let origin = match field("space origin") {
        None => [0.0; 3],
        Some(o) => {
            let v = parse_vector(o)
                .filter(|v| v.len() == 3)
                .ok_or_else(|| bad("space origin", "expected (x,y,z)".into()))?;
            [
                v[0] * unit - 0.5 * h,
                v[1] * unit - 0.5 * h,
                v[2] * unit - 0.5 * h,
            ]
        }
    };
    // Data: inline or detached.
    let raw_data: Vec<u8> = match field("data file").or(field("datafile")) {
        Some(name) => {
            let data_path = path.parent().unwrap_or(Path::new(".")).join(name);
            crate::limits::read_bytes(&data_path, budget).map_err(|e| match e {
                DeformError::BadFile { problem, .. } => bad(
                    "data file",
                    format!("`{name}` ({}): {problem}", data_path.display()),
                ),
                other => other,
            })?
        }
        None => {
            if !ended {
                return Err(bad(
                    "header",
                    "no blank line ends the header (truncated?)".into(),
                ));
            }
            bytes[pos.min(bytes.len())..].to_vec()
        }
    };
    let data = match encoding.as_str() {
        "raw" => raw_data,
        "gzip" | "gz" => {
            let mut out = Vec::with_capacity(n * width);
            flate2::read::GzDecoder::new(&raw_data[..])
                .take((n * width) as u64)
                .read_to_end(&mut out)
                .map_err(|e| {
                    DeformError::library(path, "data", "gzip stream is corrupt or truncated", e)
                })?;
            out
        }
        other => {
            return Err(bad(
                "encoding",
                format!("expected raw or gzip, got `{other}`"),
            ))
        }
    };
    if data.len() < n * width {
        return Err(bad(
            "data",
            format!(
                "expected {} bytes for sizes {sizes:?}, found {} (truncated?)",
                n * width,
                data.len()
            ),
        ));
    }
    let thresholds = thresholds.or(
        match (keys.get("tissue_threshold"), keys.get("landmark_threshold")) {
            (Some(t), Some(l)) => Some(GrayThresholds {
                tissue_min: t
                    .parse()
                    .map_err(|_| bad("tissue_threshold", "not a number".into()))?,
                landmark_min: l
                    .parse()
                    .map_err(|_| bad("landmark_threshold", "not a number".into()))?,
            }),
            _ => None,
        },
    );
    let labels = if width == 1 {
        super::labels_from_values(path, "data", &data[..n], thresholds)?
    } else {
        let vals = crate::limits::u16s(&data[..2 * n], big);
        if thresholds.is_none() {
            return Err(bad("tissue_threshold", "16-bit gray values need thresholds (key/value tissue_threshold:=, landmark_threshold:=)".into()));
        }
        super::labels_from_values(path, "data", &vals, thresholds)?
    };
    let mut volume = Volume::new([sizes[0], sizes[1], sizes[2]], h, origin)?;
    volume.labels = labels;
    volume.validate(&path.display().to_string())?;
    Ok(volume)
}

fn field_unit(unit: f64) -> &'static str {
    if unit == 1.0 {
        "m"
    } else if unit == 1e-6 {
        "um"
    } else {
        "mm (the default)"
    }
}

/// Writes labels as NRRD (uchar, `space units` mm), raw or gzip-encoded.
pub fn write(path: &Path, volume: &Volume, gzip: bool) -> Result<()> {
    use std::io::Write;
    let h_mm = volume.voxel_size_m * 1e3;
    let o = volume.origin_m.map(|c| c * 1e3 + 0.5 * h_mm);
    let mut out = format!(
        "NRRD0004\n# written by pinna\ntype: uchar\ndimension: 3\nspace: right-anterior-superior\nsizes: {} {} {}\nspace directions: ({h_mm},0,0) (0,{h_mm},0) (0,0,{h_mm})\nspace units: \"mm\" \"mm\" \"mm\"\nspace origin: ({},{},{})\nencoding: {}\n\n",
        volume.dims[0], volume.dims[1], volume.dims[2], o[0], o[1], o[2], if gzip { "gzip" } else { "raw" }
    )
    .into_bytes();
    if gzip {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(4));
        enc.write_all(&volume.labels)
            .map_err(|e| DeformError::io(path, e))?;
        out.extend(enc.finish().map_err(|e| DeformError::io(path, e))?);
    } else {
        out.extend_from_slice(&volume.labels);
    }
    std::fs::write(path, out).map_err(|e| DeformError::io(path, e))
}
