//! Property tests of every file parser of `deform` (issue 17): for any input, a value or
//! an error naming the file — never a panic, never an allocation beyond the budget.
//!
//! Each parser is fed (a) byte-level mutations (flip, insert, delete, truncate,
//! duplicate) of valid seed files and (b) structure-level variations (header fields,
//! counts, shapes, attribute values drawn from hostile ranges). Readers run with a
//! 64 MB budget, so an input that declares more must be refused before allocating.
//!
//! Cases per property: `PINNA_FUZZ_CASES` (default 64, so the whole file runs in a few
//! seconds in CI); a long run: `PINNA_FUZZ_CASES=200000 cargo test -p deform --release
//! --test fuzz_parsers`. Failures proptest finds are saved under `proptest-regressions/`
//! and replayed first on every run.

use deform::limits::MemoryBudget;
use deform::volume_io::{dicom, hdf5_volume, nrrd, triangles, voxelize};
use proptest::prelude::*;

mod common;
#[path = "../../tests/support/fuzz.rs"]
mod fuzz;
use fuzz::{config, edits, mutate, number_text, scratch, within};
use std::path::Path;

#[global_allocator]
static METER: fuzz::Meter = fuzz::Meter;

const BUDGET: MemoryBudget = MemoryBudget { bytes: 64_000_000 };

/// The most bytes a reader may hold at once on one input: the budget bounds what it
/// keeps, and decoding may hold the raw bytes beside the decoded copy.
const LIMIT: usize = 2 * BUDGET.bytes as usize;

/// The meter the properties rely on sees a large allocation, and `within` fails on it.
#[test]
fn the_allocation_meter_sees_a_large_allocation() {
    let (_, peak) = fuzz::peak_bytes_during(|| std::hint::black_box(vec![1u8; 10_000_000]).len());
    assert!((10_000_000..11_000_000).contains(&peak), "{peak}");
    let big = within(1_000_000, "a 2 MB vector", || {
        std::hint::black_box(vec![1u8; 2_000_000]).len()
    });
    assert!(big.is_err());
    assert!(within(1_000_000, "nothing", || 1).is_ok());
}

// ---------------------------------------------------------------- STL / PLY

fn cube_ply_ascii() -> Vec<u8> {
    let mut s = String::from(
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for k in 0..2 {
        for j in 0..2 {
            for i in 0..2 {
                s.push_str(&format!("{} {} {}\n", i * 2, j * 2, k * 2));
            }
        }
    }
    for q in deform::mesh_boundary::BOX_CORNER_FACES {
        s.push_str(&format!(
            "3 {} {} {}\n3 {} {} {}\n",
            q[0], q[1], q[2], q[0], q[2], q[3]
        ));
    }
    s.into_bytes()
}

fn cube_mesh() -> triangles::TriangleMesh {
    triangles::parse_mesh(Path::new("seed.ply"), &cube_ply_ascii(), 1e-3).unwrap()
}

fn cube_stl_binary() -> Vec<u8> {
    let d_tmp = scratch("seed-stl");
    let d = d_tmp.path();
    let p = d.join("cube.stl");
    triangles::write_stl(&p, &cube_mesh(), 1e-3).unwrap();
    std::fs::read(p).unwrap()
}

fn cube_stl_ascii() -> Vec<u8> {
    let m = cube_mesh();
    let mut s = String::from("solid cube\n");
    for t in &m.triangles {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in t {
            let v = m.vertices[i].map(|c| c * 1e3);
            s.push_str(&format!("   vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid cube\n");
    s.into_bytes()
}

fn cube_obj() -> Vec<u8> {
    let m = cube_mesh();
    let mut s = String::from("# cube, mm\n");
    for v in &m.vertices {
        s.push_str(&format!("v {} {} {}\n", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3));
    }
    for t in &m.triangles {
        s.push_str(&format!("f {}/1 {} {}//2\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s.into_bytes()
}

/// The OBJ seed is a valid file: the cube of the PLY seed (mutations start from a file
/// the reader accepts).
#[test]
fn obj_seed_reads_as_the_ply_cube() {
    let obj = triangles::parse_mesh(Path::new("seed.obj"), &cube_obj(), 1e-3).unwrap();
    let ply = cube_mesh();
    assert_eq!(obj.triangles.len(), ply.triangles.len());
    assert_eq!(obj.vertices.len(), ply.vertices.len());
}

/// A parsed mesh must also voxelise without a panic (on a grid of at most ~64³).
fn voxelise_small(mesh: &triangles::TriangleMesh) {
    let (lo, hi) = mesh.bounding_box();
    let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    let h = if size.is_finite() && size > 0.0 {
        size / 60.0
    } else {
        1e-4
    };
    let _ = voxelize::voxelize_with_budget(mesh, h, BUDGET);
}

fn check_mesh(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    within(LIMIT, name, || check_mesh_now(name, bytes))
}

fn check_mesh_now(name: &str, bytes: &[u8]) {
    if let Ok(mesh) = triangles::parse_mesh(Path::new(name), bytes, 1e-3) {
        for v in &mesh.vertices {
            assert!(v
                .iter()
                .all(|c| c.is_finite() && c.abs() <= triangles::MAX_COORDINATE_M));
        }
        for t in &mesh.triangles {
            assert!(t.iter().all(|&i| i < mesh.vertices.len()));
        }
        voxelise_small(&mesh);
        let c = mesh.self_crossings(4);
        assert!(c.first.len() <= 4 && c.first.len() <= c.total);
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn ply_mutations_give_a_value_or_an_error(e in edits()) {
        check_mesh("m.ply", &mutate(&cube_ply_ascii(), &e))?;
    }

    #[test]
    fn ply_hostile_headers_give_a_value_or_an_error(
        nv in number_text(), nf in number_text(), x in number_text(),
        binary in any::<bool>(), body in prop::collection::vec(any::<u8>(), 0..300),
    ) {
        let fmt = if binary { "binary_little_endian" } else { "ascii" };
        let mut b = format!(
            "ply\nformat {fmt} 1.0\nelement vertex {nv}\nproperty double x\nproperty double y\nproperty double z\nelement face {nf}\nproperty list uint uint vertex_indices\nend_header\n"
        ).into_bytes();
        if binary {
            b.extend_from_slice(&body);
        } else {
            b.extend_from_slice(format!("{x} 0 0\n0 {x} 0\n0 0 {x}\n3 0 1 2\n").as_bytes());
        }
        check_mesh("m.ply", &b)?;
    }

    #[test]
    fn obj_mutations_give_a_value_or_an_error(e in edits()) {
        check_mesh("m.obj", &mutate(&cube_obj(), &e))?;
    }

    #[test]
    fn obj_hostile_lines_give_a_value_or_an_error(
        x in number_text(), i in number_text(), j in number_text(),
        corners in 0usize..6, slashes in any::<bool>(),
    ) {
        let sep = if slashes { "/1/" } else { "" };
        let face: String = (0..corners).map(|k| format!(" {}{sep}", [&i, &j][k % 2])).collect();
        let b = format!("v {x} 0 0\nv 0 {x} 0\nv 0 0 {x}\nf 1 2 3\nf{face}\nf -1 -2 -3\n");
        check_mesh("m.obj", b.as_bytes())?;
    }

    #[test]
    fn stl_mutations_give_a_value_or_an_error(e in edits(), ascii in any::<bool>()) {
        let seed = if ascii { cube_stl_ascii() } else { cube_stl_binary() };
        check_mesh("m.stl", &mutate(&seed, &e))?;
    }

    #[test]
    fn voxelize_takes_any_coordinates(
        far in prop_oneof![any::<f64>(), Just(-1e308), Just(1e300), Just(f64::MIN_POSITIVE)],
        h in prop_oneof![any::<f64>(), Just(4e-4), Just(1e-300)],
    ) {
        let mut m = cube_mesh();
        m.vertices[0][0] = far;
        let _ = within(LIMIT, "voxelize", || voxelize::voxelize_with_budget(&m, h, BUDGET))?;
    }
}

// ---------------------------------------------------------------- NRRD

fn nrrd_seed() -> Vec<u8> {
    let mut b = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 2 2\nspacings: 0.1 0.1 0.1\nencoding: raw\n\n".to_vec();
    b.extend_from_slice(&[0, 1, 1, 0, 2, 1, 1, 1, 0, 0, 1, 0]);
    b
}

fn read_nrrd(dir: &Path, bytes: &[u8]) -> Result<(), TestCaseError> {
    let p = dir.join("v.nrrd");
    std::fs::write(&p, bytes).unwrap();
    if let Ok(v) = within(LIMIT, "nrrd", || nrrd::read_with_budget(&p, None, BUDGET))? {
        prop_assert_eq!(v.labels.len(), v.dims.iter().product::<usize>());
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn nrrd_mutations_give_a_value_or_an_error(e in edits()) {
        read_nrrd(scratch("nrrd-m").path(), &mutate(&nrrd_seed(), &e))?;
    }

    #[test]
    fn nrrd_hostile_headers_give_a_value_or_an_error(
        sizes in prop::collection::vec(prop_oneof![any::<u64>().prop_map(|v| v.to_string()), number_text()], 0..5),
        spacing in number_text(),
        ty in prop::sample::select(vec!["uchar", "ushort", "float", "int"]),
        enc in prop::sample::select(vec!["raw", "gzip", "ascii"]),
        data_file in prop::sample::select(vec!["", "/dev/zero", "/dev/urandom", ".", "missing.raw", "/proc/self/mem"]),
        body in prop::collection::vec(any::<u8>(), 0..200),
    ) {
        let mut h = format!(
            "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {}\nspacings: {spacing} {spacing} {spacing}\nencoding: {enc}\n",
            sizes.join(" ")
        );
        if !data_file.is_empty() {
            h.push_str(&format!("data file: {data_file}\n"));
        }
        h.push('\n');
        let mut b = h.into_bytes();
        b.extend_from_slice(&body);
        read_nrrd(scratch("nrrd-h").path(), &b)?;
    }
}

// ---------------------------------------------------------------- HDF5

fn write_h5(
    path: &Path,
    shape: &[usize],
    u16_values: bool,
    data: Option<&[u8]>,
    voxel: &[f64],
    origin: Option<&[f64]>,
) -> hdf5::Result<()> {
    let f = deform::hdf5_file::create(path)?;
    let n = shape
        .iter()
        .try_fold(1usize, |p, &d| p.checked_mul(d))
        .unwrap_or(usize::MAX);
    let chunk: Vec<usize> = shape.iter().map(|&n| n.clamp(1, 4)).collect();
    let ds = if u16_values {
        let b = f.new_dataset::<u16>().shape(shape.to_vec());
        if n > 64 {
            b.chunk(chunk).create("volume")?
        } else {
            b.create("volume")?
        }
    } else {
        let b = f.new_dataset::<u8>().shape(shape.to_vec());
        if n > 64 {
            b.chunk(chunk).create("volume")?
        } else {
            b.create("volume")?
        }
    };
    if let (Some(d), false) = (data, u16_values) {
        if d.len() == n {
            ds.write_raw(d)?;
        }
    }
    ds.new_attr::<f64>()
        .shape(voxel.len())
        .create("voxel_size_m")?
        .write_raw(voxel)?;
    if let Some(o) = origin {
        ds.new_attr::<f64>()
            .shape(o.len())
            .create("origin_m")?
            .write_raw(o)?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    /// Shapes up to 2³⁰ per axis (a few bytes on disk, chunked and never written) and
    /// hostile attributes: refused before reading, or read.
    #[test]
    fn hdf5_volume_shapes_and_attributes_give_a_value_or_an_error(
        shape in prop::collection::vec(prop_oneof![1usize..5, 1usize..(1 << 30)], 0..5),
        u16_values in any::<bool>(),
        labels in prop::collection::vec(0u8..4, 0..64),
        voxel in prop::collection::vec(prop_oneof![any::<f64>(), Just(1e-4), Just(0.3)], 0..4),
        origin in prop::option::of(prop::collection::vec(any::<f64>(), 0..4)),
    ) {
        let d_tmp = scratch("h5");
        let d = d_tmp.path();
        let p = d.join("v.h5");
        let _ = std::fs::remove_file(&p);
        // The hdf5 crate itself overflows on shapes whose product exceeds 2⁶⁴ when
        // creating them; such files are not made here.
        prop_assume!(shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d as u64)).is_some());
        if write_h5(&p, &shape, u16_values, Some(&labels), &voxel, origin.as_deref()).is_ok() {
            if let Ok(v) = within(LIMIT, "hdf5", || hdf5_volume::read_with_budget(&p, None, BUDGET))? {
                prop_assert_eq!(v.labels.len(), v.dims.iter().product::<usize>());
            }
        }
    }
}

// ---------------------------------------------------------------- text: CSV, JSON

fn calibration_seed() -> String {
    r#"{"image_size": [1280, 1024],
 "left": {"K": [[1500, 0, 640], [0, 1500, 512], [0, 0, 1]], "dist": [0, 0, 0, 0, 0]},
 "right": {"K": [[1500, 0, 640], [0, 1500, 512], [0, 0, 1]], "dist": [0, 0, 0, 0, 0]},
 "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [-0.05, 0, 0]}"#
        .to_string()
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn observations_csv_gives_a_value_or_an_error(
        e in edits(), bom in any::<bool>(),
        cells in prop::collection::vec(number_text(), 6),
    ) {
        let mut text = String::from("frame,id,xl,yl,xr,yr\n0,a,1,2,3,4\n");
        text.push_str(&cells.join(","));
        text.push('\n');
        let mut bytes = if bom { vec![0xEF, 0xBB, 0xBF] } else { Vec::new() };
        bytes.extend(mutate(text.as_bytes(), &e));
        let p = Path::new("obs.csv");
        if let Ok(s) = deform::limits::decode_text(&bytes, p) {
            if let Ok(rows) = within(LIMIT, "csv", || deform::stereo::parse_frame_pixel_pairs(&s, p))? {
                for r in rows {
                    prop_assert!(r.pair.left.iter().chain(&r.pair.right).all(|v| v.is_finite()));
                }
            }
            let _ = deform::stereo::parse_pixel_pairs(&s, p);
        }
    }

    #[test]
    fn calibration_json_gives_a_value_or_an_error(
        e in edits(), t in number_text(), size in number_text(),
    ) {
        let text = calibration_seed()
            .replace("-0.05", &t)
            .replace("1280", &size);
        let bytes = mutate(text.as_bytes(), &e);
        let p = Path::new("cal.json");
        if let Ok(s) = deform::limits::decode_text(&bytes, p) {
            if let Ok(cal) = serde_json::from_str::<deform::stereo::Calibration>(&s) {
                if cal.check(p).is_ok() {
                    let _ = cal.check_pixel("left", [640.0, 512.0]);
                    let _ = deform::stereo::StereoRig::new(cal);
                }
            }
        }
    }

    #[test]
    fn slice_sidecar_json_gives_a_value_or_an_error(e in edits(), h in number_text()) {
        let text = format!(r#"{{"voxel_size_m": {h}, "labels": true}}"#);
        let bytes = mutate(text.as_bytes(), &e);
        if let Ok(s) = std::str::from_utf8(&bytes) {
            if let Ok(sc) = serde_json::from_str::<deform::volume_io::slices::Sidecar>(s) {
                let _ = deform::limits::check_voxel_size(Path::new("volume.json"), "voxel_size_m", sc.voxel_size_m);
            }
        }
    }
}

// ---------------------------------------------------------------- lab tracks: DLTdv, DeepLabCut, DLT

const XYPTS_SEED: &str =
    "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y,base_cam1_X,base_cam1_Y,base_cam2_X,base_cam2_Y\n\
    610.5,480.25,655.0,470.5,700,500,745,490\nNaN,NaN,NaN,NaN,701,501,746,491\n";

const DLC_SEED: &str = "scorer,s,s,s,s,s,s\nbodyparts,tip,tip,tip,base,base,base\n\
    coords,x,y,likelihood,x,y,likelihood\n0,610.5,480.25,0.99,700,500,0.95\n1,611,481,0.2,701,501,0.97\n";

/// Two cameras' 11 DLT coefficients (easyWand's layout: a row per coefficient).
fn dlt_seed() -> String {
    let cal: deform::stereo::Calibration = serde_json::from_str(&calibration_seed()).unwrap();
    let rig = deform::stereo::DltRig::from_pinhole(&cal, [0.0, 0.0, 0.3]).unwrap();
    (0..11)
        .map(|k| format!("{},{}\n", rig.cameras[0].l[k], rig.cameras[1].l[k]))
        .collect()
}

/// Writes `bytes` as `name` in a scratch folder and reads it as a track file.
fn read_tracks(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let d = scratch("tracks");
    let p = d.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    if let Ok(t) = within(LIMIT, name, || deform::stereo::read_observations(&p))? {
        for r in &t.rows {
            prop_assert!(r
                .pair
                .left
                .iter()
                .chain(&r.pair.right)
                .all(|v| v.is_finite()));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn dltdv_xypts_gives_a_value_or_an_error(
        e in edits(), bom in any::<bool>(), cells in prop::collection::vec(number_text(), 8),
    ) {
        let mut text = String::from(XYPTS_SEED);
        text.push_str(&cells.join(","));
        text.push('\n');
        let mut bytes = if bom { vec![0xEF, 0xBB, 0xBF] } else { Vec::new() };
        bytes.extend(mutate(text.as_bytes(), &e));
        read_tracks("trial01xypts.csv", &bytes)?;
    }

    #[test]
    fn deeplabcut_csv_gives_a_value_or_an_error(
        e in edits(), bom in any::<bool>(), cells in prop::collection::vec(number_text(), 7),
    ) {
        let mut text = String::from(DLC_SEED);
        text.push_str(&cells.join(","));
        text.push('\n');
        let mut bytes = if bom { vec![0xEF, 0xBB, 0xBF] } else { Vec::new() };
        bytes.extend(mutate(text.as_bytes(), &e));
        // One camera file alone (a missing camera), and the pair of a DLC folder.
        read_tracks("earDLC_cam1.csv", &bytes)?;
        let d = scratch("dlc");
        std::fs::write(d.path().join("trial_cam1DLC_resnet50.csv"), &bytes).unwrap();
        std::fs::write(d.path().join("trial_cam2DLC_resnet50.csv"), DLC_SEED).unwrap();
        let r = within(LIMIT, "dlc folder", || deform::stereo::tracks::read_deeplabcut_folder(d.path(), Default::default()))?;
        if let Ok(t) = r {
            for row in &t.rows {
                prop_assert!(row.pair.left.iter().chain(&row.pair.right).all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn dlt_coefficients_give_a_value_or_an_error(
        e in edits(), cell in number_text(), row in 0usize..11, l in (number_text(), number_text()),
    ) {
        let mut lines: Vec<String> = dlt_seed().lines().map(str::to_string).collect();
        lines[row] = format!("{cell},{}", lines[row].split(',').nth(1).unwrap_or(""));
        let bytes = mutate(lines.join("\n").as_bytes(), &e);
        let p = Path::new("dlt_coefs.csv");
        if let Ok(s) = deform::limits::decode_text(&bytes, p) {
            if let Ok(cams) = within(LIMIT, "dlt", || deform::stereo::dlt::parse_coefficients(&s, p))? {
                if cams.len() >= 2 {
                    let rig = deform::stereo::DltRig { cameras: [cams[0], cams[1]] };
                    let px = |t: &str| t.parse::<f64>().unwrap_or(600.0);
                    let pc = deform::stereo::PixelCovariance::default();
                    if let Ok(pt) = rig.triangulate([px(&l.0), 480.0], [px(&l.1), 470.0], &pc) {
                        prop_assert!(pt.xyz.iter().all(|v| v.is_finite()));
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------- HDF5 hex meshes

proptest! {
    #![proptest_config(config())]

    /// A two-element hex mesh with a displacement field, rewritten (datasets removed,
    /// reshaped to up to 2³⁰ per axis, refilled; attributes changed), read with the budget.
    #[test]
    fn mesh_hdf5_rewrites_give_a_value_or_an_error(h5 in fuzz::h5_edits()) {
        let d = scratch("mesh");
        let p = d.path().join("shape.h5");
        let nodes: Vec<[f64; 3]> = (0..12)
            .map(|i| [1e-3 * (i % 3) as f64, 1e-3 * ((i / 3) % 2) as f64, 1e-3 * (i / 6) as f64])
            .collect();
        let elements = vec![[0, 1, 4, 3, 6, 7, 10, 9], [1, 2, 5, 4, 7, 8, 11, 10]];
        let u = vec![[1e-5, 0.0, 0.0]; 12];
        deform::mesh_io::MeshView::new(&nodes, &elements, Some(&u))
            .and_then(|m| m.write_hdf5(&p))
            .unwrap();
        if fuzz::rewrite_h5(&p, &h5).is_ok() {
            let r = within(LIMIT, "mesh", || deform::mesh_io::read_mesh_hdf5_with_budget(&p, BUDGET))?;
            if let Ok(m) = r {
                prop_assert!(m.elements.iter().flatten().all(|&i| i < m.nodes.len()));
            }
        }
    }
}

/// pydicom's `CT_small.dcm` (a 128 × 128 CT slice, explicit VR little endian), the seed of
/// the DICOM properties. Needs python3 with pydicom (scripts/setup.sh installs it); without
/// it the properties skip with a message, except under CI=true, where they fail.
fn ct_small_dicom() -> Option<Vec<u8>> {
    if !common::require_python(&["pydicom"], "DICOM mutation properties") {
        return None;
    }
    let o = std::process::Command::new("python3")
        .args([
            "-c",
            "from pydicom.data import get_testdata_file as g; print(g('CT_small.dcm'))",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Some(std::fs::read(String::from_utf8_lossy(&o.stdout).trim()).unwrap())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn dicom_mutations_give_a_value_or_an_error(e in edits()) {
        static SEED: std::sync::OnceLock<Option<Vec<u8>>> = std::sync::OnceLock::new();
        if let Some(seed) = SEED.get_or_init(ct_small_dicom) {
            let d_tmp = scratch("dicom");
            let d = d_tmp.path();
            let p = d.join("slice.dcm");
            std::fs::write(&p, mutate(seed, &e)).unwrap();
            if let Ok(s) = within(LIMIT, "dicom", || dicom::read_series(&p, BUDGET))? {
                prop_assert_eq!(s.hu.len() as u128, s.dims.iter().map(|&n| n as u128).product::<u128>());
            }
        }
    }
}

/// The hand-made hostile cases of issue 17, replayed as a corpus: each must be refused
/// with a message naming the file and the field, and quickly.
#[test]
fn issue17_corpus_is_refused_with_named_fields() {
    let d_tmp = scratch("corpus");
    let d = d_tmp.path();
    let t0 = std::time::Instant::now();
    // PLY vertex at −1e308 (the panic in voxelize.rs).
    let ply =
        String::from_utf8(cube_ply_ascii())
            .unwrap()
            .replacen("\n0 0 0\n", "\n-1e308 0 0\n", 1);
    let e = triangles::parse_mesh(Path::new("cube.ply"), ply.as_bytes(), 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cube.ply") && e.contains("-1e308"), "{e}");
    // The same vertex past the reader: voxelize refuses instead of indexing out of bounds.
    let mut m = cube_mesh();
    m.vertices[0] = [-1e305, 0.0, 0.0];
    let e = voxelize::voxelize(&m, 4e-4).unwrap_err().to_string();
    assert!(e.contains("voxel grid"), "{e}");
    // PLY declaring 10¹⁸ vertices in a tiny file.
    let ply = String::from_utf8(cube_ply_ascii())
        .unwrap()
        .replace("element vertex 8", "element vertex 1000000000000000000");
    let e = triangles::parse_mesh(Path::new("big.ply"), ply.as_bytes(), 1e-3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("big.ply") && e.contains("element"), "{e}");
    // NRRD with data file /dev/urandom: refused as a device, not read forever.
    let p = d.join("urandom.nrrd");
    std::fs::write(
        &p,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nspacings: 0.1 0.1 0.1\nencoding: raw\ndata file: /dev/urandom\n\n",
    )
    .unwrap();
    let e = nrrd::read_with_budget(&p, None, BUDGET)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("data file") && e.contains("character device"),
        "{e}"
    );
    // NRRD declaring 10⁵ × 10⁵ × 10⁵ voxels.
    let p = d.join("huge.nrrd");
    std::fs::write(
        &p,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 100000 100000 100000\nspacings: 0.1 0.1 0.1\nencoding: gzip\n\n",
    )
    .unwrap();
    let e = nrrd::read_with_budget(&p, None, BUDGET)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sizes") && e.contains("memory budget"), "{e}");
    // NRRD spacing in metres-as-millimetres: 300 mm voxels.
    let p = d.join("mm.nrrd");
    let mut b = nrrd_seed();
    let at = b.windows(4).position(|w| w == b"0.1 ").unwrap();
    b.splice(at..at + 11, b"300 300 300".iter().copied());
    std::fs::write(&p, &b).unwrap();
    let e = nrrd::read_with_budget(&p, None, BUDGET)
        .unwrap_err()
        .to_string();
    assert!(e.contains("spacings") && e.contains("0.3 m"), "{e}");
    // HDF5 /volume declaring 4096³ in a file of a few kB.
    let p = d.join("big.h5");
    write_h5(&p, &[4096, 4096, 4096], false, None, &[1e-4], None).unwrap();
    assert!(std::fs::metadata(&p).unwrap().len() < 100_000);
    let e = hdf5_volume::read_with_budget(&p, None, BUDGET)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("big.h5") && e.contains("/volume") && e.contains("[4096, 4096, 4096]"),
        "{e}"
    );
    // HDF5 whose voxel_size_m holds millimetres.
    let p = d.join("mm.h5");
    write_h5(&p, &[2, 2, 2], false, Some(&[1; 8]), &[0.3], None).unwrap();
    let e = hdf5_volume::read_with_budget(&p, None, BUDGET)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("voxel_size_m") && e.contains("millimetres") && e.contains("0.0003 m"),
        "{e}"
    );
    // A FIFO as the volume: refused, not waited on.
    #[cfg(unix)]
    {
        let fifo = d.join("pipe.nrrd");
        let _ = std::fs::remove_file(&fifo);
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(made, "mkfifo is needed for this case");
        let e = nrrd::read_with_budget(&fifo, None, BUDGET)
            .unwrap_err()
            .to_string();
        assert!(e.contains("FIFO"), "{e}");
    }
    // Calibration with T in millimetres.
    let text = calibration_seed().replace("-0.05", "-600");
    let cal: deform::stereo::Calibration = serde_json::from_str(&text).unwrap();
    let e = cal.check(Path::new("cal.json")).unwrap_err().to_string();
    assert!(
        e.contains("cal.json")
            && e.contains("`T`")
            && e.contains("millimetres")
            && e.contains("0.6 m"),
        "{e}"
    );
    // A pixel outside the image.
    let cal: deform::stereo::Calibration = serde_json::from_str(&calibration_seed()).unwrap();
    let rows =
        deform::stereo::parse_pixel_pairs("id,xl,yl,xr,yr\na,5000,10,20,30\n", Path::new("p.csv"))
            .unwrap();
    let e = deform::stereo::check_pixels_in_image(
        Path::new("p.csv"),
        &cal,
        rows.into_iter().map(|r| (None, r)),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("p.csv") && e.contains("landmark a") && e.contains("outside"),
        "{e}"
    );
    // A byte-order mark is accepted.
    let mut bom = vec![0xEF, 0xBB, 0xBF];
    bom.extend_from_slice(b"frame,id,xl,yl,xr,yr\n0,a,1,2,3,4\n");
    let text = deform::limits::decode_text(&bom, Path::new("o.csv")).unwrap();
    assert_eq!(
        deform::stereo::parse_frame_pixel_pairs(&text, Path::new("o.csv"))
            .unwrap()
            .len(),
        1
    );
    assert!(
        t0.elapsed().as_secs() < 20,
        "the corpus must be refused quickly"
    );
}
