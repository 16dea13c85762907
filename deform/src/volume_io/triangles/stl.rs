//! STL, binary and ASCII: the reader, and a binary writer.

use super::{from_soup, TriangleMesh};
use crate::error::{DeformError, Result};
use std::path::Path;

pub(super) fn read_stl(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if bytes.len() == 84 + 50 * n {
            let mut soup = Vec::with_capacity(n);
            for t in 0..n {
                let o = 84 + 50 * t + 12;
                let f = |i: usize| {
                    let p = o + 4 * i;
                    f32::from_le_bytes([bytes[p], bytes[p + 1], bytes[p + 2], bytes[p + 3]]) as f64
                };
                soup.push([[f(0), f(1), f(2)], [f(3), f(4), f(5)], [f(6), f(7), f(8)]]);
            }
            return from_soup(path, soup, unit);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        DeformError::bad_file(
            path,
            "STL",
            "neither a complete binary STL (size ≠ 84 + 50·count) nor ASCII text",
        )
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(DeformError::bad_file(path, "STL", "ASCII STL must start with `solid`; binary STL size does not match its triangle count (truncated?)"));
    }
    let mut soup = Vec::new();
    let mut corner: Vec<[f64; 3]> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("vertex") => {
                let c: Vec<f64> = words
                    .map(|w| w.parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| {
                        DeformError::bad_file(
                            path,
                            format!("line {}", line_no + 1),
                            "vertex needs three numbers",
                        )
                    })?;
                if c.len() != 3 {
                    return Err(DeformError::bad_file(
                        path,
                        format!("line {}", line_no + 1),
                        "vertex needs three numbers",
                    ));
                }
                corner.push([c[0], c[1], c[2]]);
            }
            Some("endfacet") => {
                if corner.len() != 3 {
                    return Err(DeformError::bad_file(
                        path,
                        format!("line {}", line_no + 1),
                        format!("facet has {} vertices, expected 3", corner.len()),
                    ));
                }
                soup.push([corner[0], corner[1], corner[2]]);
                corner.clear();
            }
            _ => {}
        }
    }
    from_soup(path, soup, unit)
}

/// Writes a binary STL (for tests and tools), coordinates divided by `unit_m`.
pub fn write_stl(path: &Path, mesh: &TriangleMesh, unit_m: f64) -> Result<()> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in &mesh.triangles {
        out.extend_from_slice(&[0u8; 12]);
        for &i in t {
            for c in mesh.vertices[i] {
                out.extend_from_slice(&((c / unit_m) as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    std::fs::write(path, out).map_err(|e| DeformError::io(path, e))
}
