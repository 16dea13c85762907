//! The DICOM reader (`deform::volume_io::dicom`) against pydicom: pydicom's own
//! `CT_small.dcm` and a multi-slice series written by pydicom (file names out of slice
//! order, a flipped orientation, slope 0.5), each read by both; and the bad files —
//! truncated, mixed series, missing spacing, a missing slice, a budget too small, a
//! corrupt length field.
//!
//! Needs python3 with numpy and pydicom (scripts/setup.sh installs them); skips with a
//! message without them, except under CI=true, where it fails.

// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

use deform::limits::MemoryBudget;
use deform::volume::GrayThresholds;
use deform::volume_io::{dicom, read_any, ReadOptions};
use std::path::Path;
use std::process::Command;

mod common;

fn peer_available() -> bool {
    common::require_python(&["numpy", "pydicom"], "the pydicom peer")
}

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-dicom-{name}-"))
        .tempdir()
        .unwrap()
}

fn peer(args: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/dicom_peer.py");
    let o = Command::new("python3")
        .arg(&script)
        .args(args)
        .output()
        .expect("running python3");
    assert!(
        o.status.success(),
        "dicom_peer.py {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn f32s(p: &Path) -> Vec<f32> {
    std::fs::read(p)
        .unwrap()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn meta(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    std::array::from_fn(|a| v[a].as_f64().unwrap())
}

fn assert_close(a: [f64; 3], b: [f64; 3], what: &str) {
    for k in 0..3 {
        assert!((a[k] - b[k]).abs() < 1e-9, "{what}: {a:?} vs pydicom {b:?}");
    }
}

/// The geometry and every HU value equal pydicom's reading.
fn assert_same_as_pydicom(s: &dicom::Series, expect: &Path) {
    let m = meta(&expect.join("meta.json"));
    let dims: Vec<usize> = m["dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(s.dims.to_vec(), dims);
    assert_close(s.spacing_m, vec3(&m["spacing_m"]), "spacing");
    assert_close(
        s.first_centre_m,
        vec3(&m["first_centre_m"]),
        "first voxel centre",
    );
    for q in 0..3 {
        assert_close(s.axes[q], vec3(&m["axes"][q]), "axes");
    }
    assert_eq!(s.series_uid, m["series_uid"].as_str().unwrap());
    let names: Vec<String> = s
        .files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let expected: Vec<&str> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, expected, "slice order");
    let hu = f32s(&expect.join("hu.f32"));
    assert_eq!(s.hu.len(), hu.len());
    let worst =
        s.hu.iter()
            .zip(&hu)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
    assert_eq!(worst, 0.0, "HU differ from pydicom's by up to {worst}");
}

#[test]
fn ct_small_reads_as_pydicom_reads_it() {
    if !peer_available() {
        return;
    }
    let d_tmp = scratch("ctsmall");
    let d = d_tmp.path();
    peer(&["ct-small", d.to_str().unwrap()]);
    let file = d.join("CT_small.dcm");
    let s = dicom::read_series(&file, MemoryBudget::default()).unwrap();
    assert_same_as_pydicom(&s, d);
    // HU range as pydicom has it: stored 128–2191, intercept −1024.
    let lo = s.hu.iter().cloned().fold(f32::INFINITY, f32::min);
    let hi = s.hu.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    assert_eq!((lo, hi), (-896.0, 1167.0));
    // As a volume: 0.66 mm pixels, 5 mm thick: refused as non-cubic, with the sizes.
    let t = Some(GrayThresholds {
        tissue_min: -300.0,
        landmark_min: 1500.0,
    });
    let e = dicom::read(&file, t).unwrap_err().to_string();
    assert!(
        e.contains("cubic voxels") && e.contains("0.661468") && e.contains("5.000000"),
        "{e}"
    );
}

#[test]
fn pydicom_series_reads_as_pydicom_reads_it() {
    if !peer_available() {
        return;
    }
    let d_tmp = scratch("series");
    let d = d_tmp.path();
    let (dir, expect) = (d.join("series"), d.join("expect"));
    peer(&[
        "series",
        dir.to_str().unwrap(),
        expect.to_str().unwrap(),
        "--slices",
        "7",
        "--size",
        "12",
        "--flip",
    ]);
    let s = dicom::read_series(&dir, MemoryBudget::default()).unwrap();
    assert_same_as_pydicom(&s, &expect);

    // As labels in patient axes, against numpy's flip/transpose of pydicom's HU.
    let t = GrayThresholds {
        tissue_min: -300.0,
        landmark_min: 1500.0,
    };
    let m = meta(&expect.join("meta.json"));
    let v = dicom::read(&dir, Some(t)).unwrap();
    let dims: Vec<usize> = m["label_dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(v.dims.to_vec(), dims);
    assert_close(v.origin_m, vec3(&m["label_origin_m"]), "volume origin");
    assert!((v.voxel_size_m - 1e-4).abs() < 1e-12);
    assert_eq!(v.labels, std::fs::read(expect.join("labels.u8")).unwrap());
    let c = v.label_counts();
    assert!(c[1] > 0 && c[2] > 0, "{c:?}");

    // Thresholds from volume.json, through read_any (what every CT-taking command calls).
    let none = dicom::read(&dir, None).unwrap_err().to_string();
    assert!(none.contains("tissue_threshold_hu"), "{none}");
    std::fs::write(
        dir.join(dicom::SIDECAR),
        r#"{"tissue_threshold_hu": -300, "landmark_threshold_hu": 1500}"#,
    )
    .unwrap();
    assert_eq!(read_any(&dir, &ReadOptions::default()).unwrap(), v);
}

#[test]
fn bad_dicom_files_are_named() {
    if !peer_available() {
        return;
    }
    let d_tmp = scratch("bad");
    let d = d_tmp.path();
    let (dir, expect) = (d.join("series"), d.join("expect"));
    let arg = |p: &Path| p.to_str().unwrap().to_string();
    let gen = |dir: &Path, extra: &[&str]| {
        let mut a = vec![
            "series".to_string(),
            arg(dir),
            arg(&expect),
            "--slices".into(),
            "5".into(),
            "--size".into(),
            "8".into(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        peer(&a.iter().map(String::as_str).collect::<Vec<_>>());
    };
    gen(&dir, &[]);
    let read = |p: &Path| {
        dicom::read_series(p, MemoryBudget::default())
            .unwrap_err()
            .to_string()
    };
    // Memory budget: the headers' 5 × 8 × 8 voxels × 4 bytes = 1280 B.
    let e = dicom::read_series(&dir, MemoryBudget::bytes(1000))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("5 slices of 8 × 8") && e.contains("memory budget"),
        "{e}"
    );

    // A missing slice: uneven gaps, both files named.
    let s = dicom::read_series(&dir, MemoryBudget::default()).unwrap();
    let middle = s.files[2].clone();
    let kept = std::fs::read(&middle).unwrap();
    std::fs::remove_file(&middle).unwrap();
    let e = read(&dir);
    assert!(
        e.contains("uneven slice spacing")
            && e.contains("0.200000 mm")
            && e.contains("ImagePositionPatient"),
        "{e}"
    );
    std::fs::write(&middle, &kept).unwrap();

    // Truncated: in the pixel data, and in the header.
    for cut in [kept.len() / 2 + 200, 300] {
        std::fs::write(&middle, &kept[..cut]).unwrap();
        let e = read(&dir);
        let name = middle.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            e.contains(&name) && e.contains("truncated"),
            "cut {cut}: {e}"
        );
    }
    std::fs::write(&middle, &kept).unwrap();

    // Mixed series: pydicom's CT_small copied in.
    let ct = d.join("ct");
    peer(&["ct-small", ct.to_str().unwrap()]);
    std::fs::copy(ct.join("CT_small.dcm"), dir.join("zz.dcm")).unwrap();
    let e = read(&dir);
    assert!(
        e.contains("mixes 2 series") && e.contains("SeriesInstanceUID") && e.contains("zz.dcm"),
        "{e}"
    );
    std::fs::remove_file(dir.join("zz.dcm")).unwrap();

    // A corrupt length field: CT_small's PixelData (explicit VR little endian, OW)
    // declaring 2 GB is refused naming the element, before the parser reserves it.
    let mut bytes = std::fs::read(ct.join("CT_small.dcm")).unwrap();
    let at = bytes
        .windows(6)
        .rposition(|w| w == b"\xE0\x7F\x10\x00OW")
        .expect("CT_small.dcm has an OW PixelData");
    bytes[at + 8..at + 12].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
    let corrupt = d.join("corrupt.dcm");
    std::fs::write(&corrupt, &bytes).unwrap();
    let e = read(&corrupt);
    assert!(
        e.contains("corrupt.dcm")
            && e.contains("element (7FE0,0010)")
            && e.contains("declares a value of 2147483632 bytes"),
        "{e}"
    );

    // A length the parser cannot take whole (the fuzz campaign's 775 MB case): CT_small's
    // (0029,1034) SL of 4 bytes declared 122 bytes (not a multiple of 4), and a VR that
    // does not exist. Both are refused naming the element, before the parser runs.
    let pristine = std::fs::read(ct.join("CT_small.dcm")).unwrap();
    let sl = pristine
        .windows(8)
        .position(|w| w == b"\x29\x00\x34\x10SL\x04\x00")
        .expect("CT_small.dcm has (0029,1034) SL of 4 bytes");
    let mut bytes = pristine.clone();
    bytes[sl + 6] = 122;
    std::fs::write(&corrupt, &bytes).unwrap();
    let e = read(&corrupt);
    assert!(
        e.contains("element (0029,1034)") && e.contains("122 bytes of SL values"),
        "{e}"
    );
    let mut bytes = pristine.clone();
    bytes[sl + 4] = b'z';
    std::fs::write(&corrupt, &bytes).unwrap();
    let e = read(&corrupt);
    assert!(
        e.contains("element (0029,1034)") && e.contains("`zL` is not a DICOM VR"),
        "{e}"
    );

    // Missing PixelSpacing.
    let nosp = d.join("nospacing");
    gen(&nosp, &["--no-spacing"]);
    let e = read(&nosp);
    assert!(
        e.contains("PixelSpacing (0028,0030)") && e.contains("missing"),
        "{e}"
    );

    // A folder without DICOM files is not taken for one.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(!dicom::is_dicom_folder(&empty));
    assert!(read(&empty).contains("none in the folder"));
    assert!(dicom::is_dicom_folder(&dir));
}
