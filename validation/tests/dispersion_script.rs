//! Runs `validation/dispersion/q1_q2_dispersion.py` (numpy only), whose own checks — the
//! P1 closed form, the O((kh)^{2p}) slopes of P1 and P2, the 3-D element matrices —
//! exit non-zero on failure. Skipped (with a message) where python3 has no numpy, except
//! under CI=true, where it fails; `scripts/setup.sh` installs it.

use std::process::Command;

mod common;

#[test]
fn q1_q2_dispersion_study_passes_its_checks() {
    if !common::require_python(&["numpy"], "the dispersion study") {
        return;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("dispersion")
        .join("q1_q2_dispersion.py");
    let o = Command::new("python3").arg(&script).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && out.contains("All checks passed."),
        "{}\n{}",
        out,
        String::from_utf8_lossy(&o.stderr)
    );
}
