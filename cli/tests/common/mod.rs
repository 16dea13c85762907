//! Helpers shared by the CLI integration tests (each test file is its own crate and
//! uses only some of them).
#![allow(dead_code)]

use std::process::Command;

/// The built `pinna` binary.
pub fn pinna() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pinna"))
}

/// Writes a phantom (`pinna phantom --voxel-mm VOXEL_MM --instants INSTANTS --json`)
/// into `out` and asserts that it succeeded.
pub fn write_phantom(out: &std::path::Path, voxel_mm: &str, instants: &str) {
    let o = pinna()
        .args(["phantom", "--voxel-mm", voxel_mm, "--instants", instants])
        .args(["--json", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Whether `python3` can import every module (the peer checks skip otherwise).
pub fn python_has(modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    Command::new("python3")
        .args(["-c", &code])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Whether the tests run under CI (`CI=true`), where a missing peer fails instead of
/// skipping (issue 18): CI's `scripts/setup.sh` installs every peer.
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Whether `python3` can import every module for the peer check `what`. Where it
/// cannot: under `CI=true` panics, elsewhere prints a skip message and returns false.
pub fn require_python(modules: &[&str], what: &str) -> bool {
    if python_has(modules) {
        return true;
    }
    let msg = format!(
        "{what}: python3 with {} not available (scripts/setup.sh installs them)",
        modules.join(", ")
    );
    if ci() {
        panic!("CI=true but {msg}");
    }
    eprintln!("SKIPPED {msg}");
    false
}

/// The first of `names` that is an executable file in a PATH directory.
pub fn find_on_path(names: &[&str]) -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    names.iter().find_map(|name| {
        std::env::split_paths(&path)
            .map(|dir| dir.join(name))
            .find(|p| is_executable(p))
    })
}

fn is_executable(p: &std::path::Path) -> bool {
    let Ok(meta) = std::fs::metadata(p) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        meta.is_file() && meta.permissions().mode() & 0o111 != 0
    }
    #[cfg(not(unix))]
    {
        meta.is_file()
    }
}
