//! Closed triangle surfaces: STL (binary and ASCII), PLY (ASCII and binary
//! little/big endian) and Wavefront OBJ (`v` and `f` lines; polygons split into fans)
//! readers, and where an open surface's holes are ([`TriangleMesh::holes`]).
//!
//! Vertices with bit-identical coordinates are merged (STL stores each triangle's
//! corners separately), so that edges can be matched and closedness checked.
//! Coordinates are multiplied by `unit_m` (1e-3 for files in millimetres).

use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use std::collections::HashMap;

/// Largest coordinate magnitude accepted, metres: an ear or a bat's head is centimetres
/// across; a vertex beyond this is a corrupt file or a wrong unit.
pub const MAX_COORDINATE_M: f64 = 10.0;
use std::path::Path;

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

    /// Edges used by an odd number of triangles (the boundary of an open surface),
    /// sorted; empty for a closed surface.
    pub fn odd_edges(&self) -> Vec<[usize; 2]> {
        let mut count: HashMap<[usize; 2], usize> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry([a.min(b), a.max(b)]).or_default() += 1;
            }
        }
        let mut odd: Vec<[usize; 2]> = count
            .into_iter()
            .filter(|(_, c)| c % 2 == 1)
            .map(|(e, _)| e)
            .collect();
        odd.sort_unstable();
        odd
    }

    /// The holes of an open surface: the odd edges ([`Self::odd_edges`]) grouped into
    /// connected boundary loops, largest first; empty for a closed surface.
    pub fn holes(&self) -> Vec<Hole> {
        let odd = self.odd_edges();
        // Union–find over the boundary vertices.
        let mut parent: HashMap<usize, usize> = HashMap::new();
        fn find(p: &mut HashMap<usize, usize>, v: usize) -> usize {
            let mut r = v;
            while let Some(&q) = p.get(&r) {
                if q == r {
                    break;
                }
                r = q;
            }
            p.insert(v, r);
            r
        }
        for &[a, b] in &odd {
            parent.entry(a).or_insert(a);
            parent.entry(b).or_insert(b);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent.insert(ra, rb);
            }
        }
        let mut groups: HashMap<usize, (usize, Vec<usize>)> = HashMap::new();
        for &[a, b] in &odd {
            let r = find(&mut parent, a);
            let g = groups.entry(r).or_default();
            g.0 += 1;
            g.1.extend([a, b]);
        }
        let mut holes: Vec<Hole> = groups
            .into_values()
            .map(|(edges, mut vs)| {
                vs.sort_unstable();
                vs.dedup();
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                let mut c = [0.0; 3];
                for &v in &vs {
                    for d in 0..3 {
                        lo[d] = lo[d].min(self.vertices[v][d]);
                        hi[d] = hi[d].max(self.vertices[v][d]);
                        c[d] += self.vertices[v][d] / vs.len() as f64;
                    }
                }
                Hole {
                    edges,
                    centre_m: c,
                    lo_m: lo,
                    hi_m: hi,
                }
            })
            .collect();
        holes.sort_by(|a, b| {
            b.edges
                .cmp(&a.edges)
                .then(a.centre_m[0].total_cmp(&b.centre_m[0]))
        });
        holes
    }

    /// `None` for a closed surface, else a sentence saying where its holes are
    /// (millimetres), for error messages.
    pub fn open_surface_report(&self) -> Option<String> {
        let holes = self.holes();
        if holes.is_empty() {
            return None;
        }
        let mm = |v: [f64; 3]| format!("({:.3}, {:.3}, {:.3})", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3);
        let list: Vec<String> = holes
            .iter()
            .take(3)
            .map(|h| {
                format!(
                    "{} boundary edges around {} mm, spanning {}–{} mm",
                    h.edges,
                    mm(h.centre_m),
                    mm(h.lo_m),
                    mm(h.hi_m)
                )
            })
            .collect();
        let more = if holes.len() > 3 {
            format!(" and {} more", holes.len() - 3)
        } else {
            String::new()
        };
        Some(format!(
            "the surface is open: {} hole(s) (edges used by an odd number of triangles): {}{more}; close it (e.g. fill holes in MeshLab or Blender) first",
            holes.len(),
            list.join("; ")
        ))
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

/// One hole of an open surface: a connected set of boundary edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Hole {
    /// Boundary edges in it.
    pub edges: usize,
    /// Mean of its vertices, metres.
    pub centre_m: [f64; 3],
    /// Its axis-aligned box, metres.
    pub lo_m: [f64; 3],
    /// Its axis-aligned box, metres.
    pub hi_m: [f64; 3],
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

fn read_stl(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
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

/// Wavefront OBJ: `v x y z` vertices and `f i j k …` faces (1-based indices, negative
/// ones relative to the end; `i/t/n` forms); other lines are ignored. A polygon is split
/// into a fan of triangles.
fn read_obj(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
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

#[derive(Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Vertex positions and face index lists read from a PLY body.
type PlyGeometry = (Vec<[f64; 3]>, Vec<Vec<usize>>);

/// Walks the PLY elements in file order, reading each scalar with `next(type, element
/// name)`; returns the vertex positions (`x`, `y`, `z`) and the face index lists
/// (`vertex_indices` or `vertex_index`). Other elements and properties are skipped.
fn read_ply_elements(
    elements: &[Element],
    next: &mut dyn FnMut(Scalar, &str) -> Result<f64>,
) -> Result<PlyGeometry> {
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for e in elements {
        for _ in 0..e.count {
            let mut xyz = [0.0; 3];
            let mut list = Vec::new();
            for p in &e.properties {
                match p {
                    Property::Scalar(n, t) => {
                        let v = next(*t, &e.name)?;
                        if let Some(d) = ["x", "y", "z"].iter().position(|c| c == n) {
                            xyz[d] = v;
                        }
                    }
                    Property::List(n, ct, it) => {
                        let c = next(*ct, &e.name)? as usize;
                        let items = (0..c)
                            .map(|_| next(*it, &e.name).map(|v| v as usize))
                            .collect::<Result<Vec<_>>>()?;
                        if n == "vertex_indices" || n == "vertex_index" {
                            list = items;
                        }
                    }
                }
            }
            if e.name == "vertex" {
                vertices.push(xyz);
            } else if e.name == "face" {
                faces.push(list);
            }
        }
    }
    Ok((vertices, faces))
}

fn read_ply(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
    let bad =
        |field: &str, problem: String| DeformError::bad_file(path, field.to_string(), problem);
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| bad("header", "no `end_header` line".into()))?;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header", "not ASCII".into()))?;
    let mut body = end + 10;
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b'\n') {
        body += 1;
        if bytes[body - 1] == b'\n' {
            break;
        }
    }
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("magic", "file does not start with `ply`".into()));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, _] => format = Some(f.to_string()),
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| bad("element", format!("bad count `{count}`")))?,
                properties: Vec::new(),
            }),
            ["property", "list", c, i, name] => {
                let (c, i) = (Scalar::parse(c), Scalar::parse(i));
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("property", "property before element".into()))?;
                e.properties.push(Property::List(
                    name.to_string(),
                    c.ok_or_else(|| bad("property", "unknown list count type".into()))?,
                    i.ok_or_else(|| bad("property", "unknown list item type".into()))?,
                ));
            }
            ["property", t, name] => {
                let t = Scalar::parse(t)
                    .ok_or_else(|| bad("property", format!("unknown type `{t}`")))?;
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("property", "property before element".into()))?;
                e.properties.push(Property::Scalar(name.to_string(), t));
            }
            _ => {}
        }
    }
    let format = format.ok_or_else(|| bad("format", "missing `format` line".into()))?;
    // Every element costs at least its fixed-size scalars (binary) or one byte per
    // property (ASCII): counts that the body cannot hold are refused before the walk.
    let body_len = (bytes.len() - body.min(bytes.len())) as u128;
    let mut need: u128 = 0;
    for e in &elements {
        if e.count > 0 && e.properties.is_empty() {
            return Err(bad(
                "element",
                format!(
                    "element `{}` has {} items but no properties",
                    e.name, e.count
                ),
            ));
        }
        let per: u128 = if format == "ascii" {
            e.properties.len() as u128
        } else {
            e.properties
                .iter()
                .map(|p| match p {
                    Property::Scalar(_, t) => t.size() as u128,
                    Property::List(_, c, _) => c.size() as u128,
                })
                .sum()
        };
        need = need.saturating_add(per.saturating_mul(e.count as u128));
        if need > body_len {
            return Err(bad(
                "element",
                format!(
                    "element `{}` count {} needs at least {need} bytes, the body has {body_len} (corrupt header?)",
                    e.name, e.count
                ),
            ));
        }
        let item = if e.name == "vertex" { 24 } else { 48 };
        MemoryBudget::default().check(
            path,
            &format!("element {}", e.name),
            &format!("{} items", e.count),
            e.count as u128,
            item,
        )?;
    }
    // One walk over the elements for every encoding; only reading a scalar differs.
    let (vertices, faces) = match format.as_str() {
        "ascii" => {
            let text =
                std::str::from_utf8(&bytes[body..]).map_err(|_| bad("body", "not ASCII".into()))?;
            let mut tokens = text.split_whitespace();
            read_ply_elements(&elements, &mut |_, what| {
                tokens
                    .next()
                    .ok_or_else(|| bad(what, "file ends early (truncated?)".into()))?
                    .parse::<f64>()
                    .map_err(|_| bad(what, "not a number".into()))
            })?
        }
        "binary_little_endian" | "binary_big_endian" => {
            let big = format == "binary_big_endian";
            let mut at = body;
            read_ply_elements(&elements, &mut |t, what| {
                let n = t.size();
                if at + n > bytes.len() {
                    return Err(bad(
                        what,
                        format!("file ends early at byte {} (truncated?)", bytes.len()),
                    ));
                }
                at += n;
                Ok(t.read(&bytes[at - n..at], big))
            })?
        }
        other => return Err(bad("format", format!("unsupported PLY format `{other}`"))),
    };
    let mut soup = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        if face.len() < 3 || face.iter().any(|&i| i >= vertices.len()) {
            return Err(bad(
                "face",
                format!(
                    "face {f} has fewer than 3 vertices or an index ≥ {}",
                    vertices.len()
                ),
            ));
        }
        for k in 1..face.len() - 1 {
            soup.push([vertices[face[0]], vertices[face[k]], vertices[face[k + 1]]]);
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
