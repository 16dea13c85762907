//! Issue 17 over the built binary: sizes refused before allocation, no panic on absurd
//! coordinates, unit slips named with the likely value, byte-order marks accepted,
//! `--dry-run` running the full preflight, output folders checked before solving, the
//! output-folder lock and the interrupt summary. Each case failed on the code before.

mod common;
use common::{pinna, write_phantom};

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn temp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-hostile-{name}-"))
        .tempdir()
        .unwrap()
}

/// One coarse phantom (0.4 mm, 3 instants) shared by the tests of this file. A static is
/// never dropped, so it lives under cargo's per-target scratch folder (rewritten by each
/// run) rather than in a temporary folder that nothing would remove.
fn phantom() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("hostile_input_cli-phantom");
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        write_phantom(&d, "0.4", "3");
        d
    })
}

/// A `cycle.toml` in `dir` over the phantom, with `replace` = (file name, path) pairs
/// substituting phantom files, plus `rest` sections.
fn config(dir: &Path, replace: &[(&str, &Path)], rest: &str) -> PathBuf {
    let ph = phantom();
    let file = |name: &str| -> String {
        replace
            .iter()
            .find(|(n, _)| *n == name)
            .map_or_else(|| ph.join(name), |(_, p)| p.to_path_buf())
            .display()
            .to_string()
    };
    let text = format!(
        "[input]\nct = \"{}\"\ncalibration = \"{}\"\nobservations = \"{}\"\ncorrespondence = \"{}\"\ntruth = \"{}\"\near_canal_mm = [0.0, 0.0, 2.0]\n{rest}\n[output]\ndir = \"out\"\n",
        file("ct.h5"),
        file("calibration.json"),
        file("observations.csv"),
        file("correspondence.csv"),
        file("truth.h5"),
    );
    let p = dir.join("cycle.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const ACOUSTICS: &str =
    "[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n";

fn dry_run(cfg: &Path) -> Output {
    pinna()
        .args(["cycle", "--dry-run", "--quiet", "--config"])
        .arg(cfg)
        .output()
        .unwrap()
}

fn expect_refusal(o: &Output, what: &str, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{what}: expected exit 1: {err}");
    assert!(!err.contains("panicked"), "{what}: panic: {err}");
    for n in needles {
        assert!(err.contains(n), "{what}: expected `{n}` in: {err}");
    }
}

/// One refusal case: (what, replaced phantom files, config sections, expected words).
type Case<'a> = (&'a str, Vec<(&'a str, &'a Path)>, String, Vec<&'a str>);

#[test]
fn dry_run_refuses_what_the_run_would_refuse() {
    let dir_tmp = temp("dry");
    let dir = dir_tmp.path();
    let ph = phantom();
    // CT whose voxel_size_m holds millimetres.
    let mut ct = deform::volume_io::hdf5_volume::read(&ph.join("ct.h5"), None).unwrap();
    ct.voxel_size_m *= 1e3;
    let ct_mm = dir.join("ct_mm.h5");
    deform::volume_io::hdf5_volume::write(&ct_mm, &ct).unwrap();
    // Calibration with T in millimetres.
    let mut cal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ph.join("calibration.json")).unwrap())
            .unwrap();
    for t in cal["T"].as_array_mut().unwrap() {
        *t = (t.as_f64().unwrap() * 1e3).into();
    }
    let cal_mm = dir.join("cal_mm.json");
    std::fs::write(&cal_mm, cal.to_string()).unwrap();
    // A pixel far outside the image.
    let obs = std::fs::read_to_string(ph.join("observations.csv")).unwrap();
    let mut lines: Vec<String> = obs.lines().map(String::from).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let xl = header.iter().position(|c| *c == "xl").unwrap();
    let mut row: Vec<String> = lines[1].split(',').map(String::from).collect();
    row[xl] = "250000".into();
    lines[1] = row.join(",");
    let obs_out = dir.join("obs_out.csv");
    std::fs::write(&obs_out, lines.join("\n")).unwrap();
    // A corrupt truth file.
    let truth_bad = dir.join("truth_bad.h5");
    std::fs::write(&truth_bad, b"\x89HDF\r\n\x1a\nnot really").unwrap();
    // An empty correspondence table and one with a CT id mapped twice.
    let corr = std::fs::read_to_string(ph.join("correspondence.csv")).unwrap();
    let corr_empty = dir.join("corr_empty.csv");
    std::fs::write(&corr_empty, "ct_id,observed_id\n").unwrap();
    let mut rows: Vec<&str> = corr.lines().collect();
    let first_ct = rows[1].split(',').next().unwrap().to_string();
    let twice = format!("{first_ct},not_{}", rows.len());
    rows.push(&twice);
    let corr_twice = dir.join("corr_twice.csv");
    let ct_twice = format!("ct_id {first_ct}");
    std::fs::write(&corr_twice, rows.join("\n")).unwrap();
    // A symlink loop.
    let looped = dir.join("loop.h5");
    #[cfg(unix)]
    std::os::unix::fs::symlink(&looped, &looped).unwrap();

    #[allow(unused_mut)]
    let mut cases: Vec<Case> = vec![
        (
            "direction step 1e-6",
            vec![],
            ACOUSTICS.replace("= 30", "= 1e-6"),
            vec!["acoustics.direction_step_deg = 0.000001", "at least 0.25"],
        ),
        (
            "CT voxel in mm",
            vec![("ct.h5", &ct_mm)],
            ACOUSTICS.into(),
            vec!["ct_mm.h5", "voxel_size_m", "millimetres", "0.0004 m"],
        ),
        (
            "T in mm",
            vec![("calibration.json", &cal_mm)],
            ACOUSTICS.into(),
            vec!["cal_mm.json", "`T`", "millimetres"],
        ),
        (
            "pixel outside",
            vec![("observations.csv", &obs_out)],
            ACOUSTICS.into(),
            vec!["obs_out.csv", "250000", "outside"],
        ),
        (
            "corrupt truth",
            vec![("truth.h5", &truth_bad)],
            ACOUSTICS.into(),
            vec!["truth_bad.h5", "not a readable HDF5"],
        ),
        (
            "reference frame 99",
            vec![],
            format!("[fit]\nreference_frame = 99\n{ACOUSTICS}"),
            vec!["fit.reference_frame = 99", "no observations of frame 99"],
        ),
        (
            "empty correspondence",
            vec![("correspondence.csv", &corr_empty)],
            ACOUSTICS.into(),
            vec!["corr_empty.csv", "no rows"],
        ),
        (
            "antitragus 500 mm",
            vec![],
            format!("[fit]\nantitragus_top_mm = 500\n{ACOUSTICS}"),
            vec!["fit.antitragus_top_mm = 500", "spans z"],
        ),
        (
            "CT id mapped twice",
            vec![("correspondence.csv", &corr_twice)],
            ACOUSTICS.into(),
            vec!["corr_twice.csv", ct_twice.as_str(), "maps it to"],
        ),
    ];
    #[cfg(unix)]
    cases.push((
        "symlink loop",
        vec![("ct.h5", &looped)],
        ACOUSTICS.into(),
        vec!["input.ct", "cannot open", "symbolic links"],
    ));
    for (what, replace, rest, needles) in &cases {
        let cfg = config(dir, replace, rest);
        let o = dry_run(&cfg);
        expect_refusal(&o, what, needles);
        // The real run refuses the same way, before any task.
        if *what == "CT id mapped twice" || *what == "reference frame 99" {
            let o = pinna()
                .args(["cycle", "--quiet", "--config"])
                .arg(&cfg)
                .output()
                .unwrap();
            expect_refusal(&o, what, needles);
            assert!(
                !dir.join("out").join("shapes").exists(),
                "{what}: a fit ran"
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn byte_order_marks_are_accepted_everywhere() {
    let dir_tmp = temp("bom");
    let dir = dir_tmp.path();
    let ph = phantom();
    let with_bom = |name: &str| -> PathBuf {
        let mut b = vec![0xEF, 0xBB, 0xBF];
        b.extend(std::fs::read(ph.join(name)).unwrap());
        let p = dir.join(name);
        std::fs::write(&p, b).unwrap();
        p
    };
    let (obs, corr, cal) = (
        with_bom("observations.csv"),
        with_bom("correspondence.csv"),
        with_bom("calibration.json"),
    );
    let cfg = config(
        dir,
        &[
            ("observations.csv", &obs),
            ("correspondence.csv", &corr),
            ("calibration.json", &cal),
        ],
        ACOUSTICS,
    );
    let mut toml = vec![0xEF, 0xBB, 0xBF];
    toml.extend(std::fs::read(&cfg).unwrap());
    std::fs::write(&cfg, toml).unwrap();
    let o = dry_run(&cfg);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !dir.join("out").exists(),
        "--dry-run created the output folder"
    );
    // The stereo command's pixel file too.
    let pixels = dir.join("pixels.csv");
    let text = std::fs::read_to_string(ph.join("observations.csv")).unwrap();
    let first_frame: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, l)| *i == 0 || l.starts_with("0,"))
        .map(|(_, l)| l)
        .collect();
    let mut b = vec![0xEF, 0xBB, 0xBF];
    b.extend(first_frame.join("\n").into_bytes());
    std::fs::write(&pixels, b).unwrap();
    let o = pinna()
        .args(["stereo", "triangulate", "--json", "--calibration"])
        .arg(&cal)
        .arg("--pixels")
        .arg(&pixels)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn declared_sizes_and_absurd_coordinates_are_refused_without_abort() {
    let dir_tmp = temp("sizes");
    let dir = dir_tmp.path();
    // HDF5 /volume declaring 16384³ (4.4 TB) in a few kB.
    let big = dir.join("big.h5");
    {
        let f = deform::hdf5_file::create(&big).unwrap();
        let ds = f
            .new_dataset::<u8>()
            .chunk((16, 16, 16))
            .shape((16384, 16384, 16384))
            .create("volume")
            .unwrap();
        ds.new_attr::<f64>()
            .create("voxel_size_m")
            .unwrap()
            .write_scalar(&1e-4)
            .unwrap();
    }
    assert!(std::fs::metadata(&big).unwrap().len() < 100_000);
    let o = pinna().arg("inspect").arg(&big).output().unwrap();
    expect_refusal(
        &o,
        "4096³ HDF5",
        &[
            "big.h5",
            "/volume",
            "[16384, 16384, 16384]",
            "memory budget",
        ],
    );
    // NRRD whose data file is /dev/urandom: refused at once, not read forever.
    let nrrd = dir.join("urandom.nrrd");
    std::fs::write(
        &nrrd,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 8 8 8\nspacings: 0.1 0.1 0.1\nencoding: raw\ndata file: /dev/urandom\n\n",
    )
    .unwrap();
    let t = std::time::Instant::now();
    let o = pinna().arg("inspect").arg(&nrrd).output().unwrap();
    expect_refusal(&o, "urandom", &["data file", "character device"]);
    assert!(t.elapsed().as_secs() < 30);
    // PLY cube with a vertex at −1e308 (the index-out-of-bounds panic).
    let ply = dir.join("cube.ply");
    let mut s = String::from("ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n");
    for k in 0..2 {
        for j in 0..2 {
            for i in 0..2 {
                let x = if i + j + k == 0 {
                    "-1e308".to_string()
                } else {
                    (i * 4).to_string()
                };
                s.push_str(&format!("{x} {} {}\n", j * 4, k * 4));
            }
        }
    }
    for q in [
        "0 2 3 1", "4 5 7 6", "0 1 5 4", "2 6 7 3", "0 4 6 2", "1 3 7 5",
    ] {
        s.push_str(&format!("4 {q}\n"));
    }
    std::fs::write(&ply, s).unwrap();
    let o = pinna()
        .args(["inspect", "--voxel-mm", "0.4"])
        .arg(&ply)
        .output()
        .unwrap();
    expect_refusal(&o, "PLY -1e308", &["cube.ply", "-1e308", "wrong unit"]);
    // A metres value in a millimetre flag.
    let o = pinna()
        .args(["inspect", "--voxel-mm", "0.0004"])
        .arg(&ply)
        .output()
        .unwrap();
    expect_refusal(&o, "inspect voxel", &["--voxel-mm", "did you mean 0.4 mm?"]);
    let out = dir.join("ph");
    let o = pinna()
        .args(["phantom", "--voxel-mm", "0.0004", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    expect_refusal(&o, "phantom voxel", &["--voxel-mm", "did you mean 0.4 mm?"]);
    assert!(!out.exists(), "phantom wrote output");
    let _ = std::fs::remove_dir_all(dir);
}

/// Writes `datasets` = (name, declared shape, chunk) into a new HDF5 file at `path` as
/// f64 datasets that are never written: chunked, so the file stays a few kB whatever
/// shape it declares. `sofa`: the SOFA conventions attribute `pinna lobes` checks first.
fn declared_only(path: &Path, datasets: &[(&str, &[usize], &[usize])], sofa: bool) {
    let f = deform::hdf5_file::create(path).unwrap();
    if sofa {
        let v: hdf5::types::VarLenUnicode = "FreeFieldDirectivityTF".parse().unwrap();
        f.new_attr::<hdf5::types::VarLenUnicode>()
            .create("SOFAConventions")
            .unwrap()
            .write_scalar(&v)
            .unwrap();
    }
    for (name, shape, chunk) in datasets {
        f.new_dataset::<f64>()
            .chunk(chunk.to_vec())
            .shape(shape.to_vec())
            .create(*name)
            .unwrap();
    }
    drop(f);
    assert!(std::fs::metadata(path).unwrap().len() < 100_000);
}

/// Every HDF5 dataset a reader takes from a file has its declared size checked against
/// the memory budget before it is read (not only a CT's `/volume`): a shape file's
/// `/nodes` (`pinna beampattern --shape`, the reader of the pipeline's `frame_NN.h5`), a
/// ground truth's `/nodes_m` (the preflight of `pinna cycle`) and a beampattern's
/// values (`pinna lobes`, `.h5` and `.sofa`). Each is a file of a few kB declaring
/// terabytes: a clear error naming file, dataset and size, exit 1, no abort, no output.
#[test]
fn declared_dataset_sizes_are_refused_in_every_hdf5_reader() {
    let dir_tmp = temp("datasets");
    let dir = dir_tmp.path();
    let huge = 1usize << 40;
    // A shape file whose /nodes declares 2^40 × 3 values (26 TB).
    let shape = dir.join("frame_00.h5");
    declared_only(
        &shape,
        &[
            ("nodes", &[huge, 3], &[1024, 3]),
            ("elements", &[1, 8], &[1, 8]),
        ],
        false,
    );
    let sofa_out = dir.join("bp.sofa");
    let o = pinna()
        .args(["beampattern", "--shape"])
        .arg(&shape)
        .args(["--source", "0,0,0.002", "--freqs", "60e3", "--out"])
        .arg(&sofa_out)
        .output()
        .unwrap();
    let size = format!("[{huge}, 3]");
    expect_refusal(
        &o,
        "shape /nodes",
        &["frame_00.h5", "/nodes", &size, "TB", "memory budget"],
    );
    assert!(!sofa_out.exists());
    // A ground truth whose /nodes_m declares 2^20 × 2^20 × 3 values: refused by the
    // preflight, so by --dry-run too.
    let truth = dir.join("truth.h5");
    declared_only(
        &truth,
        &[("nodes_m", &[1 << 20, 1 << 20, 3], &[1, 1024, 3])],
        false,
    );
    let cfg = config(dir, &[("truth.h5", &truth)], ACOUSTICS);
    let o = dry_run(&cfg);
    expect_refusal(
        &o,
        "truth /nodes_m",
        &[
            "truth.h5",
            "/nodes_m",
            "[1048576, 1048576, 3]",
            "memory budget",
        ],
    );
    // Beampatterns for `pinna lobes`: the plain HDF5 layout and SOFA.
    let bp = dir.join("bp.h5");
    declared_only(
        &bp,
        &[
            ("frequencies_hz", &[2], &[2]),
            ("directions_rad", &[huge, 2], &[1024, 2]),
        ],
        false,
    );
    let sofa = dir.join("big.sofa");
    declared_only(
        &sofa,
        &[
            ("N", &[2], &[2]),
            ("ReceiverPosition", &[4, 3], &[4, 3]),
            ("Data.Real", &[1, huge, 2], &[1, 1024, 2]),
        ],
        true,
    );
    for (file, field) in [(&bp, "directions_rad"), (&sofa, "Data.Real")] {
        let out = dir.join("lobes-out");
        let o = pinna()
            .arg("lobes")
            .arg(file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let name = file.file_name().unwrap().to_str().unwrap();
        expect_refusal(&o, field, &[name, field, "memory budget"]);
        assert!(!out.exists(), "{name}: lobes wrote output");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn flags_are_checked_before_any_output_or_solve() {
    let dir_tmp = temp("flags");
    let dir = dir_tmp.path();
    // demo: Hz flag given kHz names the flag and writes no phantom.
    let out = dir.join("demo");
    let o = pinna()
        .args(["demo", "--quiet", "--freqs", "60,70,80", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    expect_refusal(&o, "demo --freqs", &["--freqs", "looks like kHz", "60000"]);
    assert!(!out.join("phantom").exists(), "the demo wrote the phantom");
    // beampattern: a source in mm in the metres flag, refused before any grid.
    let shape = dir.join("block.h5");
    common::block_shape(&shape, 2e-3);
    let bp = |source: &str, out: &Path| {
        let t = std::time::Instant::now();
        let o = pinna()
            .args([
                "beampattern",
                "--quiet",
                "--boundary",
                "staircase",
                "--shape",
            ])
            .arg(&shape)
            .args([
                "--source",
                source,
                "--freqs",
                "60e3,80e3",
                "--ppw",
                "12",
                "--out",
            ])
            .arg(out)
            .output()
            .unwrap();
        (o, t.elapsed().as_secs_f64())
    };
    let (o, s) = bp("0,0,8", &dir.join("bp.sofa"));
    expect_refusal(&o, "--source mm", &["--source", "millimetres", "0,0,0.008"]);
    assert!(s < 20.0, "refused after {s} s: it solved first");
    let (o, s) = bp("0.003,0.003,0.008", &dir.join("no/such/dir/x.sofa"));
    expect_refusal(&o, "--out", &["--out", "no/such/dir", "create it first"]);
    assert!(s < 20.0, "refused after {s} s: it solved first");
    let _ = std::fs::remove_dir_all(dir);
}

/// Not a test: the lock holder of [`output_folder_lock_and_interrupt_summary`], run by it
/// as a second process (this test binary, `--ignored --exact`, with
/// `PINNA_TEST_HOLD_LOCK` = the lock file). It takes the lock as a pinna run does, says
/// `held` on stdout, and keeps the lock until its stdin closes.
#[cfg(unix)]
#[test]
#[ignore = "helper process of output_folder_lock_and_interrupt_summary"]
fn lock_holder_process() {
    use std::io::{Read, Write};
    let Some(path) = std::env::var_os("PINNA_TEST_HOLD_LOCK") else {
        return;
    };
    let mut f = std::fs::File::create(path).unwrap();
    f.lock().unwrap();
    writeln!(
        f,
        "{}\npinna cycle (the test's lock holder)",
        std::process::id()
    )
    .unwrap();
    println!("held");
    std::io::stdout().flush().unwrap();
    let _ = std::io::stdin().read_to_end(&mut Vec::new());
}

/// A second run on a locked output folder refuses naming the holder, or with
/// `--wait-lock` waits for it (and with a short limit gives up naming it); Ctrl-C prints
/// what was finished and how to resume, and exits 130.
#[cfg(unix)]
#[test]
fn output_folder_lock_and_interrupt_summary() {
    use std::io::{BufRead, Write};
    let dir_tmp = temp("lock");
    let dir = dir_tmp.path();
    let cfg = config(dir, &[], ACOUSTICS);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let lock = out.join(".pinna-run.lock");
    {
        // Hold the lock as another run would.
        let mut f = std::fs::File::create(&lock).unwrap();
        f.try_lock().unwrap();
        writeln!(f, "{}\npinna cycle (the test)", std::process::id()).unwrap();
        let o = pinna()
            .args(["cycle", "--quiet", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        expect_refusal(
            &o,
            "locked",
            &[
                "another pinna run",
                &format!("PID {}", std::process::id()),
                "--wait-lock",
            ],
        );
        assert!(!out.join("tasks").exists(), "the second run started work");
        // A demo waits for (here: gives up on) the lock before writing its phantom.
        let o = pinna()
            .args(["demo", "--quiet", "--voxel-mm", "0.4", "--instants", "2"])
            .args(["--wait-lock", "0.3", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        expect_refusal(
            &o,
            "demo locked",
            &["still locked", &format!("PID {}", std::process::id())],
        );
        assert!(!out.join("phantom").exists(), "the demo wrote its phantom");
    }
    // A holder in another process: `--wait-lock 1` waits, reports it, and gives up
    // naming the folder and the holder; `--wait-lock` without a number waits until the
    // holder ends, then runs.
    let mut holder = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "lock_holder_process", "--nocapture"])
        .env("PINNA_TEST_HOLD_LOCK", &lock)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut holder_out = std::io::BufReader::new(holder.stdout.take().unwrap());
    let mut line = String::new();
    while !line.contains("held") {
        line.clear();
        assert!(
            holder_out.read_line(&mut line).unwrap() > 0,
            "the lock holder ended before taking the lock"
        );
    }
    let holder_pid = format!("PID {}", holder.id());
    let t = std::time::Instant::now();
    let o = pinna()
        .args(["cycle", "--quiet", "--wait-lock", "1", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let waited = t.elapsed().as_secs_f64();
    expect_refusal(
        &o,
        "--wait-lock 1",
        &[
            &format!("waiting for {holder_pid} holding {}", lock.display()),
            "still locked",
            &out.display().to_string(),
            &holder_pid,
        ],
    );
    assert!(waited >= 1.0, "gave up after {waited} s");
    assert!(!out.join("tasks").exists(), "the refused run started work");

    // Waits, then runs once the holder ends (its lock file is taken over); interrupt
    // during the fits.
    let mut child = pinna()
        .args(["cycle", "--no-figures", "--wait-lock", "--config"])
        .arg(&cfg)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains("waiting for") {
                let _ = tx.send("waiting");
            }
            if line.contains("fitting") {
                let _ = tx.send("fitting");
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let seconds = std::time::Duration::from_secs;
    let waiting = rx.recv_timeout(seconds(60)) == Ok("waiting");
    // Still waiting a moment later: nothing started while the holder lives.
    std::thread::sleep(seconds(1));
    let idle = !out.join("tasks").exists() && child.try_wait().unwrap().is_none();
    drop(holder.stdin.take());
    let holder_ended = holder.wait().unwrap().success();
    let started = rx.recv_timeout(seconds(120)) == Ok("fitting");
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    let status = child.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(waiting && idle && holder_ended, "{err}");
    assert!(started && killed, "{err}");
    assert!(
        err.contains(&format!("waiting for {holder_pid} holding")),
        "{err}"
    );
    assert!(err.contains("taking over the lock"), "{err}");
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted") && err.contains("fits and") && err.contains("resume with"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
