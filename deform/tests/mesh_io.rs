//! Tests of `deform::mesh_io` and `HexMesh::boundary_faces`: read the files back with
//! independent readers (hdf5 crate; meshio and h5py through python3: skipped with a
//! message without them, except under CI=true, where the test fails).

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use deform::mesh::HexMesh;
use deform::mesh_io::{write_deformed, MeshView};
use deform::volume::{Volume, TISSUE};
use std::process::Command;

mod common;

fn mesh() -> HexMesh {
    let mut v = Volume::new([3, 2, 2], 1e-3, [0.01, 0.02, 0.03]).unwrap();
    v.labels.iter_mut().for_each(|l| *l = TISSUE);
    v.labels[0] = 0;
    HexMesh::from_volume(&v).unwrap()
}

fn field(m: &HexMesh) -> Vec<f64> {
    (0..3 * m.node_count())
        .map(|i| 1e-5 * (i as f64).sin())
        .collect()
}

#[test]
fn boundary_faces_of_a_block() {
    let mut v = Volume::new([3, 2, 2], 1.0, [0.0; 3]).unwrap();
    v.labels.iter_mut().for_each(|l| *l = TISSUE);
    let m = HexMesh::from_volume(&v).unwrap();
    let f = m.boundary_faces();
    // 2(3·2 + 3·2 + 2·2) = 32 unit squares on the surface of a 3×2×2 block
    assert_eq!(f.len(), 32);
    // Outward orientation: (p1 − p0) × (p3 − p0) points away from the element centre.
    for b in &f {
        let p: Vec<[f64; 3]> = b.nodes.iter().map(|&i| m.nodes[i]).collect();
        let a = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
        let c = [p[3][0] - p[0][0], p[3][1] - p[0][1], p[3][2] - p[0][2]];
        let n = [
            a[1] * c[2] - a[2] * c[1],
            a[2] * c[0] - a[0] * c[2],
            a[0] * c[1] - a[1] * c[0],
        ];
        let ce = m.element_centre(b.element);
        let out = [p[0][0] - ce[0], p[0][1] - ce[1], p[0][2] - ce[2]];
        assert!(n[0] * out[0] + n[1] * out[1] + n[2] * out[2] > 0.0);
    }
}

#[test]
fn hdf5_round_trip() {
    let m = mesh();
    let u = field(&m);
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-meshio-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("meshio");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("deformed.h5");
    write_deformed(&m, Some(&u), Some(&p), None).unwrap();
    let f = deform::hdf5_file::open(&p).unwrap();
    let nodes: ndarray::Array2<f64> = f.dataset("nodes").unwrap().read_2d().unwrap();
    let elems: ndarray::Array2<u64> = f.dataset("elements").unwrap().read_2d().unwrap();
    let disp: ndarray::Array2<f64> = f.dataset("displacement").unwrap().read_2d().unwrap();
    assert_eq!(nodes.dim(), (m.node_count(), 3));
    assert_eq!(elems.dim(), (m.element_count(), 8));
    for p in 0..m.node_count() {
        for d in 0..3 {
            assert_eq!(disp[(p, d)], u[3 * p + d]);
            assert_eq!(nodes[(p, d)], m.nodes[p][d] + u[3 * p + d]);
        }
    }
    for (e, conn) in m.elements.iter().enumerate() {
        for a in 0..8 {
            assert_eq!(elems[(e, a)], conn[a] as u64);
        }
    }
    // bad input is an error, not a file
    assert!(MeshView::new(&m.nodes, &m.elements, Some(&m.nodes[..1]))
        .and_then(|v| v.write_hdf5(&dir.join("bad.h5")))
        .is_err());
    assert!(!dir.join("bad.h5").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn vtk_and_hdf5_read_by_meshio_and_h5py() {
    if !common::require_python(&["meshio", "h5py", "numpy"], "the meshio/h5py check") {
        return;
    }
    let m = mesh();
    let u = field(&m);
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-meshio-py-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("meshio-py");
    std::fs::create_dir_all(&dir).unwrap();
    let vtk = dir.join("deformed.vtk");
    let h5 = dir.join("deformed.h5");
    write_deformed(&m, Some(&u), Some(&h5), Some(&vtk)).unwrap();
    let (pos, _) = deform::mesh_io::deformed_nodes(&m, &u).unwrap();
    // The expected values, written as text for python to compare against.
    let want_pts: Vec<String> = pos
        .iter()
        .map(|p| format!("[{:e},{:e},{:e}]", p[0], p[1], p[2]))
        .collect();
    let want_u: Vec<String> = (0..m.node_count())
        .map(|p| format!("[{:e},{:e},{:e}]", u[3 * p], u[3 * p + 1], u[3 * p + 2]))
        .collect();
    let want_c: Vec<String> = m.elements.iter().map(|e| format!("{:?}", e)).collect();
    let script = format!(
        "import meshio, numpy as np, sys\n\
         m = meshio.read(sys.argv[1])\n\
         P = np.array([{}]); U = np.array([{}]); C = np.array([{}])\n\
         assert np.allclose(m.points, P, rtol=1e-15, atol=0), 'points'\n\
         hexes = [c.data for c in m.cells if c.type == 'hexahedron']\n\
         assert len(hexes) == 1 and (hexes[0] == C).all(), 'cells'\n\
         assert np.allclose(m.point_data['displacement'], U, rtol=1e-15, atol=0), 'displacement'\n\
         import h5py\n\
         f = h5py.File(sys.argv[2], 'r')\n\
         assert np.allclose(f['nodes'][:], P, rtol=1e-15, atol=0)\n\
         assert (f['elements'][:] == C).all() and f['elements'].dtype == np.uint64\n\
         assert np.allclose(f['displacement'][:], U, rtol=1e-15, atol=0)\n",
        want_pts.join(","),
        want_u.join(","),
        want_c.join(",")
    );
    let out = Command::new("python3")
        .arg("-c")
        .arg(&script)
        .arg(&vtk)
        .arg(&h5)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python check failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Writes `path` with `create`, starts a child while the file is open, closes the file and
/// reopens it with `open` while the child still runs: the reopen's result.
fn reopen_while_a_child_holds_the_descriptor(
    path: &std::path::Path,
    create: fn(&std::path::Path) -> hdf5::Result<hdf5::File>,
    open: fn(&std::path::Path) -> hdf5::Result<hdf5::File>,
) -> hdf5::Result<Vec<f64>> {
    let mut child = {
        let f = create(path).unwrap();
        f.new_dataset_builder()
            .with_data(&[1.0f64, 2.0])
            .create("x")
            .unwrap();
        Command::new("sleep").arg("5").spawn().unwrap()
    };
    let reread = open(path).and_then(|f| f.dataset("x")?.read_raw());
    child.kill().ok();
    child.wait().ok();
    reread
}

/// The CI failure this guards against: a child process started while an HDF5 file is open
/// inherits its descriptor (HDF5 does not open with O_CLOEXEC), and with HDF5's default
/// advisory lock a later open of the file fails with EAGAIN for as long as the child runs.
#[test]
fn a_child_started_while_a_file_is_open_does_not_block_reopening_it() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-h5lock-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("h5lock");
    std::fs::create_dir_all(&dir).unwrap();
    // HDF5's defaults: the hazard is real on this machine.
    let locked = reopen_while_a_child_holds_the_descriptor(
        &dir.join("locked.h5"),
        |p| hdf5::File::create(p),
        |p| hdf5::File::open(p),
    );
    let error = locked.expect_err("HDF5's locking open should fail while a child holds the lock");
    assert!(error.to_string().contains("lock"), "{error}");
    // pinna's open and create: the reopen succeeds.
    let unlocked = reopen_while_a_child_holds_the_descriptor(
        &dir.join("unlocked.h5"),
        deform::hdf5_file::create,
        deform::hdf5_file::open,
    );
    assert_eq!(unlocked.unwrap(), [1.0, 2.0]);
    std::fs::remove_dir_all(&dir).ok();
}

/// `read_shape_hdf5` tells a hex mesh from a labelled volume by the datasets and reads
/// either whole; a file with neither is refused, naming the datasets it looked for.
#[test]
fn shape_file_is_a_mesh_or_a_volume_by_its_datasets() {
    use deform::mesh_io::{read_shape_hdf5, ShapeHdf5};
    let dir = tempfile::Builder::new()
        .prefix("pinna-shape-")
        .tempdir()
        .unwrap();
    let m = mesh();
    let mesh_path = dir.path().join("mesh.h5");
    MeshView::new(&m.nodes, &m.elements, None)
        .and_then(|v| v.write_hdf5(&mesh_path))
        .unwrap();
    match read_shape_hdf5(&mesh_path).unwrap() {
        ShapeHdf5::Mesh(f) => {
            assert_eq!(f.nodes, m.nodes);
            assert_eq!(f.elements, m.elements);
            assert!(f.displacement.is_none());
        }
        ShapeHdf5::Volume(_) => panic!("a hex mesh read as a volume"),
    }
    let mut v = Volume::new([3, 2, 2], 1e-3, [0.01, 0.02, 0.03]).unwrap();
    v.labels[4] = TISSUE;
    let volume_path = dir.path().join("volume.h5");
    deform::volume_io::hdf5_volume::write(&volume_path, &v).unwrap();
    match read_shape_hdf5(&volume_path).unwrap() {
        ShapeHdf5::Volume(r) => {
            assert_eq!(r.labels, v.labels);
            assert_eq!(r.dims, v.dims);
        }
        ShapeHdf5::Mesh(_) => panic!("a volume read as a hex mesh"),
    }
    let neither = dir.path().join("neither.h5");
    hdf5::File::create(&neither)
        .unwrap()
        .new_dataset::<f64>()
        .shape([2])
        .create("other")
        .unwrap();
    let e = read_shape_hdf5(&neither).unwrap_err().to_string();
    assert!(
        e.contains("neither.h5") && e.contains("/nodes") && e.contains("/volume"),
        "{e}"
    );
}
