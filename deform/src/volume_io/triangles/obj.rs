//! Wavefront OBJ: `v` and `f` lines, polygons split into fans.

use super::{from_soup, TriangleMesh};
use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use std::path::Path;

/// Wavefront OBJ: `v x y z` vertices and `f i j k …` faces (1-based indices, negative
/// ones relative to the end; `i/t/n` forms); other lines are ignored. A polygon is split
/// into a fan of triangles.
pub(super) fn read_obj(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
    let text = crate::limits::decode_text(bytes, path)?;
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut soup = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let bad =
            |problem: String| DeformError::bad_file(path, format!("line {}", line_no + 1), problem);
        match words.next() {
            Some("v") => {
                let c: Vec<f64> = words
                    .take(3)
                    .map(|w| w.parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad("`v` needs three numbers".into()))?;
                if c.len() != 3 {
                    return Err(bad("`v` needs three numbers".into()));
                }
                vertices.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let mut ids = Vec::new();
                for w in words {
                    let i: i64 = w
                        .split('/')
                        .next()
                        .unwrap_or("")
                        .parse()
                        .map_err(|_| bad(format!("face index `{w}` is not an integer")))?;
                    let n = vertices.len() as i64;
                    let k = if i > 0 { i - 1 } else { n + i };
                    if i == 0 || k < 0 || k >= n {
                        return Err(bad(format!(
                            "face index {i}: only {n} vertices are defined above this line"
                        )));
                    }
                    ids.push(k as usize);
                }
                if ids.len() < 3 {
                    return Err(bad(format!(
                        "face with {} vertices, expected at least 3",
                        ids.len()
                    )));
                }
                // A face of k corners is k − 2 triangles of 72 bytes: a file of short
                // index words could ask for ~36× its size, so the soup is held to the
                // budget as it grows.
                let triangles = soup.len() + ids.len() - 2;
                if triangles > soup.capacity() {
                    MemoryBudget::default().check(
                        path,
                        &format!("line {} (face)", line_no + 1),
                        &format!("{triangles} triangles"),
                        triangles as u128,
                        std::mem::size_of::<[[f64; 3]; 3]>() as u128,
                    )?;
                }
                for t in 1..ids.len() - 1 {
                    soup.push([vertices[ids[0]], vertices[ids[t]], vertices[ids[t + 1]]]);
                }
            }
            _ => {}
        }
    }
    from_soup(path, soup, unit)
}
