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

#[path = "../../../tests/support/python_peer.rs"]
mod python_peer;
// Each test crate uses only some of them.
#[allow(unused_imports)]
pub use python_peer::{ci, python_has, require_python};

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
