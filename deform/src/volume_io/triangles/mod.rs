//! Closed triangle surfaces: STL (binary and ASCII), PLY (ASCII and binary
//! little/big endian) and Wavefront OBJ (`v` and `f` lines; polygons split into fans)
//! readers, where an open surface's holes are ([`TriangleMesh::holes`]) and where a
//! surface crosses itself ([`TriangleMesh::self_crossings`]).
//!
//! Vertices with bit-identical coordinates are merged (STL stores each triangle's
//! corners separately), so that edges can be matched and closedness checked.
//! Coordinates are multiplied by `unit_m` (1e-3 for files in millimetres).
//!
//! The concepts, one module each: the readers of each format (`stl`, `obj`,
//! `ply`), the boundary of an open surface (`holes`) and its self-crossings
//! (`crossings`); here the mesh, the merging
//! of vertices and the choice of reader.

mod crossings;
mod holes;
mod obj;
mod ply;
mod stl;

use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use obj::read_obj;
use ply::read_ply;
use std::collections::HashMap;
use std::path::Path;
use stl::read_stl;

pub use crossings::{Crossing, Crossings};
pub use holes::{open_surface_message, Hole};
pub use stl::write_stl;

/// Largest coordinate magnitude accepted, metres: an ear or a bat's head is centimetres
/// across; a vertex beyond this is a corrupt file or a wrong unit.
pub const MAX_COORDINATE_M: f64 = 10.0;

/// An indexed triangle surface, metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions, metres.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[usize; 3]>,
}

impl TriangleMesh {
    /// Enclosed volume by the divergence theorem, (1/6)Σ a·(b × c), absolute value.
    pub fn enclosed_volume(&self) -> f64 {
        let mut v = 0.0;
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices[i]);
            v += a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]);
        }
        (v / 6.0).abs()
    }

    /// Axis-aligned bounding box.
    pub fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &self.vertices {
            for d in 0..3 {
                lo[d] = lo[d].min(v[d]);
                hi[d] = hi[d].max(v[d]);
            }
        }
        (lo, hi)
    }
}

/// Builds an indexed mesh from triangle corner triples, merging identical vertices.
fn from_soup(path: &Path, soup: Vec<[[f64; 3]; 3]>, unit: f64) -> Result<TriangleMesh> {
    let mut index: HashMap<[u64; 3], usize> = HashMap::new();
    let mut mesh = TriangleMesh::default();
    for (t, tri) in soup.iter().enumerate() {
        let mut ids = [0usize; 3];
        for (k, v) in tri.iter().enumerate() {
            if v.iter().any(|c| !c.is_finite()) {
                return Err(DeformError::bad_file(
                    path,
                    format!("triangle {t}"),
                    "non-finite vertex coordinate",
                ));
            }
            if let Some(c) = v.iter().find(|c| (*c * unit).abs() > MAX_COORDINATE_M) {
                let unit_name = if unit == 1e-3 {
                    "mm".to_string()
                } else {
                    format!("{unit} m")
                };
                return Err(DeformError::bad_file(
                    path,
                    format!("triangle {t}"),
                    format!(
                        "vertex coordinate {c:e} (unit {unit_name}) is {:.3e} m from the origin, \
                         beyond the {MAX_COORDINATE_M} m an ear or head surface can reach \
                         (corrupt file or wrong unit?)",
                        (c * unit).abs()
                    ),
                ));
            }
            let key = v.map(|c| (c + 0.0).to_bits());
            ids[k] = *index.entry(key).or_insert_with(|| {
                mesh.vertices.push(v.map(|c| c * unit));
                mesh.vertices.len() - 1
            });
        }
        if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
            mesh.triangles.push(ids);
        }
    }
    Ok(mesh)
}

/// Reads an STL, PLY or OBJ file (by extension). The file must be a regular file within the
/// default [`MemoryBudget`]; PLY element counts are checked against the file's length.
pub fn read_mesh(path: &Path, unit_m: f64) -> Result<TriangleMesh> {
    let bytes = crate::limits::read_bytes(path, MemoryBudget::default())?;
    parse_mesh(path, &bytes, unit_m)
}

/// Parses STL or PLY bytes; `path` names the source in errors and gives the format
/// by its extension.
pub fn parse_mesh(path: &Path, bytes: &[u8], unit_m: f64) -> Result<TriangleMesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mesh = match ext.as_str() {
        "stl" => read_stl(path, bytes, unit_m)?,
        "ply" => read_ply(path, bytes, unit_m)?,
        "obj" => read_obj(path, bytes, unit_m)?,
        _ => {
            return Err(DeformError::bad_file(
                path,
                "extension",
                "expected .stl, .ply or .obj",
            ))
        }
    };
    if mesh.triangles.is_empty() {
        return Err(DeformError::bad_file(
            path,
            "triangles",
            "the surface has no (non-degenerate) triangles",
        ));
    }
    Ok(mesh)
}
