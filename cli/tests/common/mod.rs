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

/// A 3 × 3 × 3 block of hex elements of edge `edge_m` metres (VTK node order), written as
/// a shape file.
pub fn block_shape(path: &std::path::Path, edge_m: f64) {
    let n = 4;
    let id = |i: usize, j: usize, k: usize| i + n * (j + n * k);
    let mut nodes = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                nodes.push([i as f64 * edge_m, j as f64 * edge_m, k as f64 * edge_m]);
            }
        }
    }
    let mut elements = Vec::new();
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                elements.push([
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    deform::mesh_io::MeshView::new(&nodes, &elements, None)
        .and_then(|m| m.write_hdf5(path))
        .unwrap();
}

#[cfg(unix)]
pub mod chromium;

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
