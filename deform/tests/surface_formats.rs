//! Surface meshes in every format `pinna beampattern --surface` and the voxeliser take
//! (issue 16, item 1): binary and ASCII STL, PLY, OBJ of one closed solid read to the
//! same mesh with the analytic enclosed volume; meshio (an independent reader, through
//! python3) reads the files pinna wrote to the same counts and volume; an open surface
//! is reported with where its hole is.
//!
//! The meshio check skips with a message without python3/meshio, except under CI=true,
//! where it fails (scripts/setup.sh installs meshio).

// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

use deform::volume_io::triangles::{read_mesh, write_stl, TriangleMesh};
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-surf-{name}-"))
        .tempdir()
        .unwrap()
}

/// An axis-aligned box 4 × 3 × 2 mm at (1, 2, 3) mm, as 6 quads (outward), millimetres.
fn box_quads() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let (o, s) = ([1.0, 2.0, 3.0], [4.0, 3.0, 2.0]);
    let v: Vec<[f64; 3]> = (0..8)
        .map(|c| {
            [
                o[0] + s[0] * (c & 1) as f64,
                o[1] + s[1] * ((c >> 1) & 1) as f64,
                o[2] + s[2] * (c >> 2) as f64,
            ]
        })
        .collect();
    // z = lo, z = hi, y = lo, y = hi, x = lo, x = hi
    let q = deform::mesh_boundary::BOX_CORNER_FACES.to_vec();
    (v, q)
}

const VOLUME_M3: f64 = 4.0 * 3.0 * 2.0 * 1e-9;

/// OBJ (with a negative-index face when `negative`; meshio misreads those), ASCII PLY
/// and ASCII STL of the quads.
fn write_all(d: &Path, quads: &[[usize; 4]], v: &[[f64; 3]], negative: bool) -> Vec<PathBuf> {
    let tris: Vec<[usize; 3]> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    // OBJ: quads, 1-based, with texture/normal index forms and a negative index.
    let mut obj = String::from("# box\no box\n");
    for p in v {
        obj.push_str(&format!("v {} {} {}\nvn 0 0 1\n", p[0], p[1], p[2]));
    }
    for (k, q) in quads.iter().enumerate() {
        if k == 0 && negative {
            let n = v.len() as i64;
            obj.push_str(&format!(
                "f {} {} {} {}\n",
                q[0] as i64 - n,
                q[1] as i64 - n,
                q[2] as i64 - n,
                q[3] as i64 - n
            ));
        } else {
            obj.push_str(&format!(
                "f {}/1/1 {}//1 {} {}\n",
                q[0] + 1,
                q[1] + 1,
                q[2] + 1,
                q[3] + 1
            ));
        }
    }
    let mut ply = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        v.len(),
        tris.len()
    );
    for p in v {
        ply.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    for t in &tris {
        ply.push_str(&format!("3 {} {} {}\n", t[0], t[1], t[2]));
    }
    let mut stl = String::from("solid box\n");
    for t in &tris {
        stl.push_str("  facet normal 0 0 0\n    outer loop\n");
        for &i in t {
            stl.push_str(&format!(
                "      vertex {} {} {}\n",
                v[i][0], v[i][1], v[i][2]
            ));
        }
        stl.push_str("    endloop\n  endfacet\n");
    }
    stl.push_str("endsolid box\n");
    let paths = vec![
        d.join("box.obj"),
        d.join("box.ply"),
        d.join("box_ascii.stl"),
    ];
    std::fs::write(&paths[0], obj).unwrap();
    std::fs::write(&paths[1], ply).unwrap();
    std::fs::write(&paths[2], stl).unwrap();
    paths
}

#[test]
fn every_format_reads_the_same_closed_solid() {
    let d_tmp = scratch("formats");
    let d = d_tmp.path();
    let (v, q) = box_quads();
    let mut paths = write_all(d, &q, &v, true);
    let first = read_mesh(&paths[0], 1e-3).unwrap();
    let bin = d.join("box_binary.stl");
    write_stl(&bin, &first, 1e-3).unwrap();
    paths.push(bin);
    for p in &paths {
        let m: TriangleMesh = read_mesh(p, 1e-3).unwrap();
        assert_eq!(
            (m.vertices.len(), m.triangles.len()),
            (8, 12),
            "{}",
            p.display()
        );
        assert!(m.open_surface_report().is_none(), "{}", p.display());
        let vol = m.enclosed_volume();
        assert!(
            (vol - VOLUME_M3).abs() < 1e-6 * VOLUME_M3,
            "{}: {vol}",
            p.display()
        );
    }
    // An OBJ index past the vertices is named with its line.
    let bad = d.join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap();
    let e = read_mesh(&bad, 1e-3).unwrap_err().to_string();
    assert!(
        e.contains("bad.obj") && e.contains("line 4") && e.contains("only 3 vertices"),
        "{e}"
    );
}

#[test]
fn an_open_surface_says_where_its_hole_is() {
    let d_tmp = scratch("open");
    let d = d_tmp.path();
    let (v, mut q) = box_quads();
    q.remove(1); // the z = 5 mm face
    let paths = write_all(d, &q, &v, true);
    for p in &paths {
        let m = read_mesh(p, 1e-3).unwrap();
        let holes = m.holes();
        assert_eq!(holes.len(), 1, "{}", p.display());
        assert_eq!(holes[0].edges, 4);
        let c = holes[0].centre_m;
        for (a, want) in [3.0e-3, 3.5e-3, 5.0e-3].iter().enumerate() {
            assert!((c[a] - want).abs() < 1e-12, "hole centre {c:?}");
        }
        let r = m.open_surface_report().unwrap();
        assert!(
            r.contains("1 hole") && r.contains("(3.000, 3.500, 5.000) mm"),
            "{r}"
        );
        // The voxeliser refuses it with the same report.
        let e = deform::volume_io::voxelize::voxelize(&m, 2e-4)
            .unwrap_err()
            .to_string();
        assert!(e.contains("(3.000, 3.500, 5.000) mm"), "{e}");
    }
}

#[test]
fn meshio_reads_what_pinna_reads() {
    if !common::require_python(&["meshio", "numpy"], "the meshio check") {
        return;
    }
    let d_tmp = scratch("meshio");
    let d = d_tmp.path();
    let (v, q) = box_quads();
    let mut paths = write_all(d, &q, &v, false);
    let bin = d.join("box_binary.stl");
    write_stl(&bin, &read_mesh(&paths[0], 1e-3).unwrap(), 1e-3).unwrap();
    paths.push(bin);
    // meshio: triangulate polygons, merge duplicate STL corners, then the volume by the
    // divergence theorem in numpy; printed in mm³.
    let code = "import meshio, numpy as np, sys\n\
         for p in sys.argv[1:]:\n\
         \x20   m = meshio.read(p)\n\
         \x20   pts = np.asarray(m.points, dtype=float)\n\
         \x20   tris = []\n\
         \x20   for c in m.cells:\n\
         \x20       for f in np.asarray(c.data):\n\
         \x20           tris += [[f[0], f[k], f[k + 1]] for k in range(1, len(f) - 1)]\n\
         \x20   t = pts[np.asarray(tris)]\n\
         \x20   vol = abs(np.einsum('ij,ij->i', t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)\n\
         \x20   print(len(tris), repr(float(vol)))\n";
    let o = Command::new("python3")
        .arg("-c")
        .arg(code)
        .args(&paths)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for (line, p) in out.lines().zip(&paths) {
        let mut w = line.split_whitespace();
        let n: usize = w.next().unwrap().parse().unwrap();
        let vol_mm3: f64 = w.next().unwrap().parse().unwrap();
        let m = read_mesh(p, 1e-3).unwrap();
        assert_eq!(n, m.triangles.len(), "{}", p.display());
        assert!(
            (vol_mm3 * 1e-9 - m.enclosed_volume()).abs() < 1e-6 * VOLUME_M3,
            "{}: meshio {vol_mm3} mm³ vs pinna {}",
            p.display(),
            m.enclosed_volume() * 1e9
        );
    }
    assert_eq!(out.lines().count(), paths.len());
}
