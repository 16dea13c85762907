//! Readers round-trip through the writer; voxelisation reproduces enclosed volumes;
//! bad input gives errors naming the file and the problem.

use deform::volume::{Volume, LANDMARK, TISSUE};
use deform::volume_io::{self, hdf5_volume, nrrd, slices, triangles, voxelize, ReadOptions};
use std::path::Path;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-volio-{name}-"))
        .tempdir()
        .unwrap()
}

/// A small volume with all three labels and a non-trivial origin.
fn sample_volume() -> Volume {
    let mut v = Volume::new([7, 5, 4], 1.2e-4, [1e-3, -2e-3, 3.5e-4]).unwrap();
    for idx in 0..v.len() {
        let [i, j, k] = v.ijk(idx);
        v.labels[idx] = if (i + 2 * j + 3 * k) % 5 == 0 {
            TISSUE
        } else {
            0
        };
    }
    v.labels[3] = LANDMARK;
    v
}

#[test]
fn hdf5_round_trip() {
    let d_tmp = scratch("h5");
    let d = d_tmp.path();
    let v = sample_volume();
    let p = d.join("v.h5");
    hdf5_volume::write(&p, &v).unwrap();
    assert_eq!(hdf5_volume::read(&p, None).unwrap(), v);
    assert_eq!(volume_io::read_any(&p, &ReadOptions::default()).unwrap(), v);
}

#[test]
fn nrrd_round_trip_raw_and_gzip() {
    let d_tmp = scratch("nrrd");
    let d = d_tmp.path();
    let v = sample_volume();
    for gzip in [false, true] {
        let p = d.join(format!("v{gzip}.nrrd"));
        nrrd::write(&p, &v, gzip).unwrap();
        let r = nrrd::read(&p, None).unwrap();
        assert_eq!(r.dims, v.dims);
        assert_eq!(r.labels, v.labels);
        assert!((r.voxel_size_m - v.voxel_size_m).abs() < 1e-15);
        for k in 0..3 {
            assert!((r.origin_m[k] - v.origin_m[k]).abs() < 1e-12);
        }
        // Through the HDF5 writer and back: equal.
        let h = d.join(format!("v{gzip}.h5"));
        hdf5_volume::write(&h, &r).unwrap();
        assert_eq!(hdf5_volume::read(&h, None).unwrap(), r);
    }
}

#[test]
fn slice_stack_round_trip_and_gray_thresholds() {
    let d_tmp = scratch("slices");
    let d = d_tmp.path();
    let v = sample_volume();
    slices::write_labels(d, &v).unwrap();
    let r = slices::read(d, None).unwrap();
    assert_eq!(r, v);
    // 16-bit gray slices with thresholds from the sidecar.
    let g_tmp = scratch("slices16");
    let g = g_tmp.path();
    let [nx, ny, nz] = v.dims;
    for k in 0..nz {
        let px: Vec<u16> = (0..nx * ny)
            .map(|ij| [100u16, 30000, 60000][v.labels[k * nx * ny + ij] as usize])
            .collect();
        let img =
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(nx as u32, ny as u32, px)
                .unwrap();
        img.save(g.join(format!("z{k}.png"))).unwrap();
    }
    std::fs::write(
        g.join("volume.json"),
        format!(r#"{{"voxel_size_m": {}, "origin_m": [0.001, -0.002, 0.00035], "tissue_threshold": 20000, "landmark_threshold": 50000}}"#, v.voxel_size_m),
    )
    .unwrap();
    assert_eq!(slices::read(g, None).unwrap(), v);
}

fn expect_err(result: deform::Result<Volume>, needles: &[&str]) {
    let msg = result.expect_err("bad input must be refused").to_string();
    for n in needles {
        assert!(msg.contains(n), "error `{msg}` should mention `{n}`");
    }
}

#[test]
fn bad_inputs_name_the_file_and_the_problem() {
    let d_tmp = scratch("bad");
    let d = d_tmp.path();
    // Slice stack with mixed sizes.
    let mixed = d.join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    image::GrayImage::new(4, 4)
        .save(mixed.join("a1.png"))
        .unwrap();
    image::GrayImage::new(5, 4)
        .save(mixed.join("a2.png"))
        .unwrap();
    std::fs::write(
        mixed.join("volume.json"),
        r#"{"voxel_size_m": 1e-4, "labels": true}"#,
    )
    .unwrap();
    expect_err(slices::read(&mixed, None), &["a2.png", "one size"]);
    // Missing sidecar.
    let nosidecar = d.join("nosidecar");
    std::fs::create_dir_all(&nosidecar).unwrap();
    image::GrayImage::new(4, 4)
        .save(nosidecar.join("a.png"))
        .unwrap();
    expect_err(slices::read(&nosidecar, None), &["volume.json"]);
    // Malformed sidecar (unknown key, wrong type).
    std::fs::write(nosidecar.join("volume.json"), r#"{"voxel_size": 1e-4}"#).unwrap();
    expect_err(
        slices::read(&nosidecar, None),
        &["volume.json", "voxel_size"],
    );
    // Truncated NRRD.
    let v = sample_volume();
    let p = d.join("t.nrrd");
    nrrd::write(&p, &v, false).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
    expect_err(nrrd::read(&p, None), &["t.nrrd", "truncated"]);
    let pg = d.join("tg.nrrd");
    nrrd::write(&pg, &v, true).unwrap();
    let bytes = std::fs::read(&pg).unwrap();
    std::fs::write(&pg, &bytes[..bytes.len() - 12]).unwrap();
    expect_err(nrrd::read(&pg, None), &["tg.nrrd"]);
    // HDF5 without /volume.
    let h = d.join("novol.h5");
    {
        let f = deform::hdf5_file::create(&h).unwrap();
        f.new_dataset::<u8>().shape(3).create("other").unwrap();
    }
    expect_err(hdf5_volume::read(&h, None), &["novol.h5", "/volume"]);
    // Empty volume.
    let e = d.join("empty.h5");
    hdf5_volume::write(&e, &Volume::new([3, 3, 3], 1e-4, [0.0; 3]).unwrap()).unwrap();
    expect_err(hdf5_volume::read(&e, None), &["empty.h5", "empty"]);
    // Open STL.
    let mut sphere = uv_sphere(1.0, 8, 16);
    sphere.triangles.truncate(sphere.triangles.len() - 3);
    let s = d.join("open.stl");
    triangles::write_stl(&s, &sphere, 1.0).unwrap();
    expect_err(
        volume_io::read_any(
            &s,
            &ReadOptions {
                voxel_size_m: Some(0.1),
                mesh_unit_m: Some(1.0),
                ..Default::default()
            },
        ),
        &["open.stl", "open"],
    );
}

/// A closed UV sphere (outward triangles), radius `r`.
fn uv_sphere(r: f64, rings: usize, segments: usize) -> triangles::TriangleMesh {
    let mut vertices = vec![[0.0, 0.0, r]];
    for i in 1..rings {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / segments as f64;
            vertices.push([
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                r * th.cos(),
            ]);
        }
    }
    vertices.push([0.0, 0.0, -r]);
    let ring = |i: usize, j: usize| 1 + (i - 1) * segments + (j % segments);
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        let south = vertices.len() - 1;
        triangles.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            triangles.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            triangles.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    triangles::TriangleMesh {
        vertices,
        triangles,
    }
}

#[test]
fn sphere_voxel_volume_matches_the_mesh_volume() {
    // R/h = 20: the voxel count × h³ must match the polyhedron's own volume to 1 %
    // (the reference is the divergence-theorem volume of the same triangles, not 4πR³/3).
    let sphere = uv_sphere(1.0, 64, 128);
    let exact = 4.0 / 3.0 * std::f64::consts::PI;
    assert!((sphere.enclosed_volume() / exact - 1.0).abs() < 2e-3);
    let h: f64 = 1.0 / 20.0;
    let v = voxelize::voxelize(&sphere, h).unwrap();
    let vox = v.label_counts()[1] as f64 * h.powi(3);
    let rel = vox / sphere.enclosed_volume() - 1.0;
    assert!(rel.abs() < 0.01, "relative volume error {rel}");
    // Through the STL writer/reader (binary, f32 coordinates): same answer.
    let d_tmp = scratch("sphere");
    let d = d_tmp.path();
    let p = d.join("s.stl");
    triangles::write_stl(&p, &sphere, 1e-3).unwrap();
    let back = triangles::read_mesh(&p, 1e-3).unwrap();
    assert_eq!(back.triangles.len(), sphere.triangles.len());
    assert!(back.odd_edges().is_empty());
    let v2 = voxelize::voxelize(&back, h).unwrap();
    assert!((v2.label_counts()[1] as f64 * h.powi(3) / vox - 1.0).abs() < 1e-3);
}

#[test]
fn ply_ascii_and_binary_read_the_same_surface() {
    let d_tmp = scratch("ply");
    let d = d_tmp.path();
    let s = uv_sphere(2.0, 6, 10);
    let mut ascii = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        s.vertices.len(),
        s.triangles.len()
    );
    for v in &s.vertices {
        ascii += &format!("{} {} {}\n", v[0] as f32, v[1] as f32, v[2] as f32);
    }
    for t in &s.triangles {
        ascii += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    std::fs::write(d.join("a.ply"), ascii).unwrap();
    let mut bin = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        s.vertices.len(),
        s.triangles.len()
    )
    .into_bytes();
    for v in &s.vertices {
        for c in v {
            bin.extend_from_slice(&((*c as f32) as f64).to_le_bytes());
        }
    }
    for t in &s.triangles {
        bin.push(3);
        for &i in t {
            bin.extend_from_slice(&(i as u32).to_le_bytes());
        }
    }
    std::fs::write(d.join("b.ply"), bin).unwrap();
    let a = triangles::read_mesh(&d.join("a.ply"), 1.0).unwrap();
    let b = triangles::read_mesh(&d.join("b.ply"), 1.0).unwrap();
    assert_eq!(a.triangles, b.triangles);
    for (p, q) in a.vertices.iter().zip(&b.vertices) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() < 1e-6, "{p:?} vs {q:?}");
        }
    }
    assert!((a.enclosed_volume() - s.enclosed_volume()).abs() < 1e-5 * s.enclosed_volume());
}

/// The shared bat-head surface (`../shared/data`): voxelised at 0.1 mm its volume is
/// ≈ 1440 mm³ (stated with the data); we require 2 % against the triangles' own
/// divergence-theorem volume and report both. The STL may not be copied into the
/// repository, so the test is ignored by default and `scripts/test.sh` runs it by name
/// where the file is beside the workspace (and says so where it is not), rather than
/// passing without running.
#[test]
#[ignore = "needs ../shared/data/bat-head-sonotracelab.stl beside the workspace (run by scripts/test.sh where it is)"]
fn bat_head_stl_volume() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/bat-head-sonotracelab.stl");
    assert!(
        path.exists(),
        "the bat-head STL {} is absent (read in place from ../shared/data beside the workspace, whose README forbids copies in the repository)",
        path.display()
    );
    let mesh = triangles::read_mesh(&path, 1e-3).unwrap();
    let mesh_mm3 = mesh.enclosed_volume() * 1e9;
    assert!(
        (mesh_mm3 / 1440.0 - 1.0).abs() < 0.02,
        "mesh volume {mesh_mm3} mm³"
    );
    let h: f64 = 1e-4;
    let v = voxelize::voxelize(&mesh, h).unwrap();
    let vox_mm3 = v.label_counts()[1] as f64 * h.powi(3) * 1e9;
    eprintln!("bat head: mesh {mesh_mm3:.1} mm³, voxels {vox_mm3:.1} mm³ at 0.1 mm");
    assert!(
        (vox_mm3 / mesh_mm3 - 1.0).abs() < 0.02,
        "voxel volume {vox_mm3} vs mesh {mesh_mm3}"
    );
}

#[test]
fn hdf5_gray_values_with_threshold_attributes() {
    let d_tmp = scratch("h5gray");
    let d = d_tmp.path();
    let v = sample_volume();
    let p = d.join("gray.h5");
    {
        let f = deform::hdf5_file::create(&p).unwrap();
        let [nx, ny, nz] = v.dims;
        let gray: Vec<u16> = v
            .labels
            .iter()
            .map(|&l| [500u16, 20_000, 41_000][l as usize])
            .collect();
        let arr = ndarray::Array3::from_shape_vec((nz, ny, nx), gray).unwrap();
        let ds = f
            .new_dataset_builder()
            .with_data(&arr)
            .create("volume")
            .unwrap();
        ds.new_attr::<f64>()
            .create("voxel_size_m")
            .unwrap()
            .write_scalar(&v.voxel_size_m)
            .unwrap();
        ds.new_attr::<f64>()
            .shape(3)
            .create("origin_m")
            .unwrap()
            .write_raw(&v.origin_m)
            .unwrap();
        ds.new_attr::<f64>()
            .create("tissue_threshold")
            .unwrap()
            .write_scalar(&10_000.0)
            .unwrap();
        ds.new_attr::<f64>()
            .create("landmark_threshold")
            .unwrap()
            .write_scalar(&40_000.0)
            .unwrap();
    }
    assert_eq!(hdf5_volume::read(&p, None).unwrap(), v);
    // Without thresholds, 16-bit gray values are refused with the attribute named.
    let q = d.join("gray-nothresholds.h5");
    {
        let f = deform::hdf5_file::create(&q).unwrap();
        let ds = f
            .new_dataset::<u16>()
            .shape((2, 2, 2))
            .create("volume")
            .unwrap();
        ds.new_attr::<f64>()
            .create("voxel_size_m")
            .unwrap()
            .write_scalar(&1e-4)
            .unwrap();
    }
    expect_err(
        hdf5_volume::read(&q, None),
        &["gray-nothresholds.h5", "tissue_threshold"],
    );
}
