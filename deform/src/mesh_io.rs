//! Writers for hex meshes (undeformed or deformed) with an optional displacement field.
//!
//! **HDF5** ([`MeshView::write_hdf5`]), datasets at the file root:
//! * `/nodes` — `n × 3` f64, node positions in metres (for a deformed mesh: the
//!   *deformed* positions `x + u`);
//! * `/elements` — `m × 8` u64, node indices in VTK_HEXAHEDRON vertex order
//!   ([`crate::mesh`]);
//! * `/displacement` — `n × 3` f64, metres (present only when a field is given);
//! * root attribute `units = "m"`.
//!
//! **VTK** ([`MeshView::write_vtk`]): legacy `UNSTRUCTURED_GRID` format 3.0, BINARY
//! (big-endian), cell type 12 (VTK_HEXAHEDRON), optional point data `displacement`
//! (3 components, double). ParaView and meshio read it.
//!
//! Both write to a temporary file in the target folder and rename it into place.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use crate::mesh::HexMesh;
use std::io::Write;
use std::path::Path;

/// A hex mesh to write: node positions (metres), VTK-ordered hex connectivity and an
/// optional per-node displacement field (metres), checked for consistency once.
#[derive(Clone, Copy, Debug)]
pub struct MeshView<'a> {
    // Private: a view exists only through `new`'s checks.
    nodes: &'a [[f64; 3]],
    elements: &'a [[usize; 8]],
    displacement: Option<&'a [[f64; 3]]>,
}

impl<'a> MeshView<'a> {
    /// Errors when a displacement field is not one vector per node or an element names a
    /// node that does not exist.
    pub fn new(
        nodes: &'a [[f64; 3]],
        elements: &'a [[usize; 8]],
        displacement: Option<&'a [[f64; 3]]>,
    ) -> Result<Self> {
        if let Some(d) = displacement {
            crate::error::check_len(
                "mesh writer: displacement vectors (one per node)",
                d.len(),
                nodes.len(),
            )?;
        }
        crate::error::check_element_nodes("mesh writer", elements, nodes.len())?;
        Ok(MeshView {
            nodes,
            elements,
            displacement,
        })
    }

    /// Writes nodes, connectivity and the displacement field (if any) to HDF5.
    pub fn write_hdf5(&self, path: &Path) -> Result<()> {
        let (nodes, elements, displacement) = (self.nodes, self.elements, self.displacement);
        let h5 = |e: hdf5::Error| DeformError::library(path, "hdf5", "the HDF5 write failed", e);
        pinna_util::write_atomic(path, |tmp| {
            let file = crate::hdf5_file::create(tmp).map_err(h5)?;
            let n = ndarray::Array2::from_shape_fn((nodes.len(), 3), |(i, d)| nodes[i][d]);
            file.new_dataset_builder()
                .with_data(&n)
                .create("nodes")
                .map_err(h5)?;
            let e =
                ndarray::Array2::from_shape_fn((elements.len(), 8), |(i, a)| elements[i][a] as u64);
            file.new_dataset_builder()
                .with_data(&e)
                .create("elements")
                .map_err(h5)?;
            if let Some(d) = displacement {
                let d = ndarray::Array2::from_shape_fn((d.len(), 3), |(i, k)| d[i][k]);
                file.new_dataset_builder()
                    .with_data(&d)
                    .create("displacement")
                    .map_err(h5)?;
            }
            let units: hdf5::types::VarLenUnicode = "m".parse().expect("ascii");
            file.new_attr::<hdf5::types::VarLenUnicode>()
                .create("units")
                .and_then(|a| a.write_scalar(&units))
                .map_err(h5)?;
            Ok(())
        })
    }
}

/// A hex mesh read back from [`MeshView::write_hdf5`]'s layout.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshFile {
    /// `/nodes`, metres.
    pub nodes: Vec<[f64; 3]>,
    /// `/elements`, VTK hexahedron order.
    pub elements: Vec<[usize; 8]>,
    /// `/displacement`, metres, when present.
    pub displacement: Option<Vec<[f64; 3]>>,
}

/// Reads `/nodes`, `/elements` and (if present) `/displacement` of a mesh HDF5 file.
/// Each dataset's shape is checked against the default [`MemoryBudget`] before it is read.
pub fn read_mesh_hdf5(path: &Path) -> Result<MeshFile> {
    read_mesh_hdf5_with_budget(path, MemoryBudget::default())
}

/// [`read_mesh_hdf5`] with an explicit memory budget for each dataset.
pub fn read_mesh_hdf5_with_budget(path: &Path, budget: MemoryBudget) -> Result<MeshFile> {
    let file = crate::hdf5_file::open(path).map_err(h5(path, "file"))?;
    read_mesh_open(&file, path, budget)
}

/// What an HDF5 shape file holds, recognised by its datasets.
#[derive(Clone, Debug, PartialEq)]
pub enum ShapeHdf5 {
    /// `/nodes`, `/elements` and maybe `/displacement`: a hex mesh ([`MeshView::write_hdf5`]).
    Mesh(MeshFile),
    /// `/volume`: a labelled volume ([`crate::volume_io::hdf5_volume`]).
    Volume(crate::volume::Volume),
}

/// Reads an HDF5 shape file — a hex mesh or a labelled volume, whichever its datasets
/// say — opening it once; each dataset's declared size is checked against the default
/// budget before it is read.
pub fn read_shape_hdf5(path: &Path) -> Result<ShapeHdf5> {
    crate::limits::regular_file_len(path)?;
    let file = crate::hdf5_file::open(path).map_err(h5(path, "file"))?;
    let budget = MemoryBudget::default();
    if file.link_exists("nodes") && file.link_exists("elements") {
        read_mesh_open(&file, path, budget).map(ShapeHdf5::Mesh)
    } else if file.link_exists("volume") {
        crate::volume_io::hdf5_volume::read_open(&file, path, None, budget).map(ShapeHdf5::Volume)
    } else {
        Err(DeformError::bad_file(
            path,
            "datasets",
            "neither `/nodes` and `/elements` (a hex mesh) nor `/volume` (a labelled volume)",
        ))
    }
}

fn h5<'a>(path: &'a Path, what: &str) -> impl Fn(hdf5::Error) -> DeformError + 'a {
    let what = what.to_string();
    move |e: hdf5::Error| DeformError::library(path, what.clone(), "the HDF5 read failed", e)
}

/// [`read_mesh_hdf5_with_budget`] from a file already open (`path` names it in errors).
fn read_mesh_open(file: &hdf5::File, path: &Path, budget: MemoryBudget) -> Result<MeshFile> {
    let h5 = |what: &str| h5(path, what);
    let rows3 = |name: &str| -> Result<Vec<[f64; 3]>> {
        let d = file.dataset(name).map_err(h5(name))?;
        // The declared size against the budget before anything is read.
        budget.check_dataset::<f64>(path, &format!("/{name}"), &d)?;
        let a = d.read_2d::<f64>().map_err(h5(name))?;
        if a.ncols() != 3 {
            return Err(DeformError::bad_file(
                path,
                name,
                format!("expected n × 3, found {:?}", a.shape()),
            ));
        }
        Ok(a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
    };
    let nodes = rows3("nodes")?;
    let e = file.dataset("elements").map_err(h5("elements"))?;
    budget.check_dataset::<u64>(path, "/elements", &e)?;
    let e = e.read_2d::<u64>().map_err(h5("elements"))?;
    if e.ncols() != 8 {
        return Err(DeformError::bad_file(
            path,
            "elements",
            format!("expected m × 8, found {:?}", e.shape()),
        ));
    }
    let elements: Vec<[usize; 8]> = e
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|a| r[a] as usize))
        .collect();
    let displacement = if file.link_exists("displacement") {
        let d = rows3("displacement")?;
        if d.len() != nodes.len() {
            return Err(DeformError::bad_file(
                path,
                "displacement",
                format!(
                    "{} rows; expected {} like /nodes (metres)",
                    d.len(),
                    nodes.len()
                ),
            ));
        }
        Some(d)
    } else {
        None
    };
    if let Some(bad) = elements
        .iter()
        .position(|e| e.iter().any(|&p| p >= nodes.len()))
    {
        return Err(DeformError::bad_file(
            path,
            "elements",
            format!("element {bad} refers to a node ≥ {}", nodes.len()),
        ));
    }
    Ok(MeshFile {
        nodes,
        elements,
        displacement,
    })
}

impl MeshView<'_> {
    /// Writes a legacy binary VTK unstructured grid of hexahedra, with point data
    /// `displacement` when given.
    pub fn write_vtk(&self, path: &Path) -> Result<()> {
        let (nodes, elements, displacement) = (self.nodes, self.elements, self.displacement);
        if nodes.len() > i32::MAX as usize {
            return Err(DeformError::OutOfRange {
                what: "legacy VTK: node count",
                value: nodes.len() as f64,
                expected: "≤ i32::MAX (mesh too large for legacy VTK)",
            });
        }
        if elements.len() * 9 > i32::MAX as usize {
            return Err(DeformError::OutOfRange {
                what: "legacy VTK: cell list size (9 per element)",
                value: (elements.len() * 9) as f64,
                expected: "≤ i32::MAX (mesh too large for legacy VTK)",
            });
        }
        let io = |e: std::io::Error| DeformError::io(path, e);
        pinna_util::write_atomic(path, |tmp| {
            let f = std::fs::File::create(tmp).map_err(io)?;
            let mut w = std::io::BufWriter::new(f);
            let header = format!(
            "# vtk DataFile Version 3.0\npinna hex mesh (metres)\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS {} double\n",
            nodes.len()
        );
            write_be_vectors(&mut w, &header, nodes).map_err(io)?;
            write!(w, "\nCELLS {} {}\n", elements.len(), 9 * elements.len()).map_err(io)?;
            for e in elements {
                w.write_all(&8i32.to_be_bytes()).map_err(io)?;
                for &p in e {
                    w.write_all(&(p as i32).to_be_bytes()).map_err(io)?;
                }
            }
            write!(w, "\nCELL_TYPES {}\n", elements.len()).map_err(io)?;
            for _ in elements {
                w.write_all(&12i32.to_be_bytes()).map_err(io)?;
            }
            if let Some(d) = displacement {
                let header = format!(
                    "\nPOINT_DATA {}\nVECTORS displacement double\n",
                    nodes.len()
                );
                write_be_vectors(&mut w, &header, d).map_err(io)?;
            }
            w.write_all(b"\n").map_err(io)?;
            w.flush().map_err(io)?;
            Ok(())
        })
    }
}

/// Writes `header`, then `vectors` as big-endian doubles (a legacy VTK binary block).
fn write_be_vectors(w: &mut impl Write, header: &str, vectors: &[[f64; 3]]) -> std::io::Result<()> {
    w.write_all(header.as_bytes())?;
    for v in vectors.iter().flatten() {
        w.write_all(&v.to_be_bytes())?;
    }
    Ok(())
}

/// Per-node 3-vectors (positions or displacements), metres.
pub type NodeVectors = Vec<[f64; 3]>;

/// Deformed positions `x + u` and displacements for a displacement vector `u` of
/// length 3n (dof `3p + d`).
pub fn deformed_nodes(mesh: &HexMesh, u: &[f64]) -> Result<(NodeVectors, NodeVectors)> {
    crate::error::check_len(
        "deformed nodes: displacement entries (3 per node)",
        u.len(),
        3 * mesh.node_count(),
    )?;
    let disp: Vec<[f64; 3]> = (0..mesh.node_count())
        .map(|p| [u[3 * p], u[3 * p + 1], u[3 * p + 2]])
        .collect();
    let pos = mesh
        .nodes
        .iter()
        .zip(&disp)
        .map(|(x, d)| [x[0] + d[0], x[1] + d[1], x[2] + d[2]])
        .collect();
    Ok((pos, disp))
}

/// Writes the mesh deformed by `u` (3n, metres) to HDF5 and/or VTK; `u = None` writes
/// the undeformed mesh without a displacement field.
pub fn write_deformed(
    mesh: &HexMesh,
    u: Option<&[f64]>,
    hdf5_path: Option<&Path>,
    vtk_path: Option<&Path>,
) -> Result<()> {
    let (pos, disp) = match u {
        Some(u) => {
            let (p, d) = deformed_nodes(mesh, u)?;
            (p, Some(d))
        }
        None => (mesh.nodes.clone(), None),
    };
    let view = MeshView::new(&pos, &mesh.elements, disp.as_deref())?;
    if let Some(p) = hdf5_path {
        view.write_hdf5(p)?;
    }
    if let Some(p) = vtk_path {
        view.write_vtk(p)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hdf5_round_trip_and_bad_layout() {
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-meshio-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("meshio");
        std::fs::create_dir_all(&dir).unwrap();
        let nodes: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                [
                    (i & 1) as f64,
                    ((i >> 1) & 1) as f64 * 0.5,
                    (i >> 2) as f64 * 1e-3,
                ]
            })
            .collect();
        let elements = vec![[0, 1, 3, 2, 4, 5, 7, 6]];
        let disp: Vec<[f64; 3]> = nodes.iter().map(|p| [p[2], -p[0], 0.25]).collect();
        let p = dir.join("m.h5");
        MeshView::new(&nodes, &elements, Some(&disp))
            .and_then(|m| m.write_hdf5(&p))
            .unwrap();
        let back = read_mesh_hdf5(&p).unwrap();
        assert_eq!(back.nodes, nodes);
        assert_eq!(back.elements, elements);
        assert_eq!(back.displacement.as_deref(), Some(&disp[..]));
        MeshView::new(&nodes, &elements, None)
            .and_then(|m| m.write_hdf5(&p))
            .unwrap();
        assert!(read_mesh_hdf5(&p).unwrap().displacement.is_none());
        let e = read_mesh_hdf5(&dir.join("missing.h5"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.h5"), "{e}");
        // Each dataset's declared size is checked against the budget before it is read.
        let e = read_mesh_hdf5_with_budget(&p, MemoryBudget::bytes(100))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.h5") && e.contains("/nodes") && e.contains("[8, 3]"),
            "{e}"
        );
        assert!(e.contains("memory budget"), "{e}");
        // A displacement with another row count than /nodes is refused.
        {
            let f = hdf5::File::open_rw(&p).unwrap();
            f.new_dataset::<f64>()
                .shape((4, 3))
                .create("displacement")
                .unwrap()
                .write_raw(&[0.0; 12])
                .unwrap();
        }
        let e = read_mesh_hdf5(&p).unwrap_err().to_string();
        assert!(
            e.contains("displacement") && e.contains("4 rows; expected 8"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
