//! PLY, ASCII and binary little/big endian: the header's elements and properties, then
//! the vertex and face data.

use super::{from_soup, TriangleMesh};
use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use std::path::Path;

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

pub(super) fn read_ply(path: &Path, bytes: &[u8], unit: f64) -> Result<TriangleMesh> {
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
