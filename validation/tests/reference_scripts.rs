//! The reference values of `validation/reference/` are what their scripts write: runs
//! `reference/check_against_shared.py --regenerate`, which reruns `farfield_directivity.py`
//! (scipy.special), `ks_2samp.py` (scipy.stats) and `stereo_opencv.py` (OpenCV) into a
//! temporary folder and compares them with the committed files (and the committed files
//! with `../shared/reference/` where that folder exists), exiting non-zero on a
//! difference above each file's tolerance. Needs python3 with numpy, scipy and OpenCV
//! (scripts/setup.sh installs them): skipped with a message without them, except under
//! CI=true, where it fails.

use std::process::Command;

mod common;

#[test]
fn reference_files_are_what_their_scripts_write() {
    if !common::require_python(&["numpy", "scipy", "cv2"], "the reference regeneration") {
        return;
    }
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/check_against_shared.py");
    let o = Command::new("python3")
        .arg(&script)
        .arg("--regenerate")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}");
    assert!(
        o.status.success() && out.matches("regenerated vs committed").count() == 3,
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
