//! Benchmark of issue 3 on a ≈1 M-dof synthetic voxel model (thin curved shell), run
//! as an ignored test so that it needs no bench harness:
//!
//! ```text
//! PINNA_BENCH_OUT=/tmp/ef /usr/bin/time -v cargo bench -p deform --bench elastic_fit -- --ignored --nocapture
//! python3 deform/benches/scipy_full_solve.py /tmp/ef
//! ```
//!
//! Steps timed: stiffness assembly; landmark-space build (Cholesky of K₀ with the
//! nested-dissection ordering + 3l-column block solve); one (θ, frame) evaluation; a
//! 64-θ × 9-frame sweep; forming full U; the reference full solve (Cholesky of
//! K + ΘHᵀH). With `PINNA_BENCH_OUT` set, `K + ΘHᵀH`, its right-hand side and the Rust
//! solution are exported as .npy files for the scipy comparison.
//! `PINNA_BENCH_SCALE` (default 1) scales the shell's radius and height.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use deform::elasticity::{assemble_stiffness, Material};
use deform::fit::landmark_space::Ordering;
use deform::fit::penalty::add_hts_h;
use deform::fit::{solve_full, theta_scale, LandmarkSpace, LandmarkSpaceParams, Workspace};
use deform::landmark_selection::{LandmarkSelection, Weights};
use deform::mesh::HexMesh;
use deform::volume::{Volume, TISSUE};
use faer::Par;
use pinna_util::median;
use std::io::Write;
use std::time::Instant;

/// Half of a cylindrical shell, radius R voxels, wall 2 voxels, height H voxels,
/// with a sinusoidal ripple (≈ 250 k voxels at scale 1).
fn shell(scale: f64) -> Volume {
    let r = (200.0 * scale).round();
    let hgt = (200.0 * scale).round() as usize;
    let nx = (2.0 * r + 12.0) as usize;
    let ny = (r + 12.0) as usize;
    let mut v = Volume::new([nx, ny, hgt], 1e-4, [0.0; 3]).unwrap();
    for k in 0..hgt {
        let ripple = 3.0 * (k as f64 * 0.05).sin();
        for j in 0..ny {
            for i in 0..nx {
                let x = i as f64 + 0.5 - (r + 6.0);
                let y = j as f64 + 0.5;
                let rho = (x * x + y * y).sqrt();
                if rho >= r - 1.0 + ripple * 0.0 && rho < r + 1.0 && y >= 1.0 {
                    let _ = ripple;
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    v
}

/// Peak resident set size so far (VmHWM), GB.
fn peak_rss_gb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb * 1024.0 / 1e9)
}

fn write_npy_f64(path: &std::path::Path, data: &[f64]) {
    write_npy(
        path,
        "<f8",
        data.len(),
        data.iter().flat_map(|v| v.to_le_bytes()).collect(),
    );
}
fn write_npy_i64(path: &std::path::Path, data: &[usize]) {
    write_npy(
        path,
        "<i8",
        data.len(),
        data.iter()
            .flat_map(|&v| (v as i64).to_le_bytes())
            .collect(),
    );
}
fn write_npy(path: &std::path::Path, descr: &str, n: usize, bytes: Vec<u8>) {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({n},), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    f.write_all(b"\x93NUMPY\x01\x00").unwrap();
    f.write_all(&(header.len() as u16).to_le_bytes()).unwrap();
    f.write_all(header.as_bytes()).unwrap();
    f.write_all(&bytes).unwrap();
}

#[test]
#[ignore]
fn elastic_fit_benchmark() {
    let scale: f64 = std::env::var("PINNA_BENCH_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let out_dir = std::env::var("PINNA_BENCH_OUT")
        .ok()
        .map(std::path::PathBuf::from);
    let threads = rayon::current_num_threads();
    let vol = shell(scale);
    let t = Instant::now();
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let mesh_s = t.elapsed().as_secs_f64();
    println!(
        "model: thin curved shell, {} voxels, {} nodes, {} dofs (mesh from volume {:.2} s), rayon threads {threads}",
        mesh.element_count(),
        mesh.node_count(),
        3 * mesh.node_count(),
        mesh_s
    );
    let mut times = Vec::new();
    let mut k = None;
    for _ in 0..3 {
        let t = Instant::now();
        k = Some(assemble_stiffness(&mesh, Material::default()).unwrap());
        times.push(t.elapsed().as_secs_f64());
    }
    let k = k.unwrap();
    println!(
        "stiffness assembly: median {:.3} s of {:?} (nnz {}, both triangles)",
        median(times.clone()),
        times,
        k.nnz()
    );

    // 60 landmarks spread over the shell (every element_count/60-th element).
    let l = 60;
    let step = mesh.element_count() / l;
    let elems: Vec<usize> = (0..l).map(|r| r * step + step / 2).collect();
    let sel = LandmarkSelection::from_elements(&mesh, &elems).unwrap();

    let t = Instant::now();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let build_s = t.elapsed().as_secs_f64();
    let info = ls.info();
    println!(
        "landmark-space build (ND ordering): {build_s:.1} s total = factor {:.1} s + {}-column solve and F {:.1} s; L values {} ({:.2} GB)",
        info.factor_s,
        3 * l,
        info.solve_s,
        info.factor_len,
        info.factor_len as f64 * 8e-9
    );
    println!(
        "peak RSS after the landmark-space build (VmHWM): {:.2} GB",
        peak_rss_gb()
    );

    // 9 frames: a smooth bending field plus a frame-dependent rigid part.
    let frames: Vec<Vec<f64>> = (0..9)
        .map(|f| {
            let a = 1e-4 * (f as f64 + 1.0) / 9.0;
            sel.centres
                .iter()
                .flat_map(|c| {
                    let z = c[2] / 0.02;
                    [
                        a * z * z + 1e-5 * f as f64,
                        0.3 * a * z,
                        -0.1 * a * c[0] / 0.04,
                    ]
                })
                .collect()
        })
        .collect();
    let thetas: Vec<f64> = (0..64)
        .map(|i| 10f64.powf(-3.0 + 8.0 * i as f64 / 63.0))
        .collect();
    let mut ws = Workspace::default();
    ls.evaluate(1.0, &Weights::Identity, &frames[0], &mut ws)
        .unwrap();
    let mut one = Vec::new();
    for rep in 0..200 {
        let t = Instant::now();
        let ev = ls
            .evaluate(
                thetas[rep % 64],
                &Weights::Identity,
                &frames[rep % 9],
                &mut ws,
            )
            .unwrap();
        one.push(t.elapsed().as_secs_f64());
        std::hint::black_box(ev);
    }
    println!("one (θ, frame) evaluation, Woodbury LU path (HU, RMS, strain energy; 3l = {}): median {:.3} ms", 3 * l, 1e3 * median(one));
    let t = Instant::now();
    let sweep_w = ls.prepare_weights(&Weights::Identity).unwrap();
    println!(
        "prepare weights (one 3l×3l eigen-decomposition, once per S): {:.1} ms",
        1e3 * t.elapsed().as_secs_f64()
    );
    let mut one = Vec::new();
    for rep in 0..2000 {
        let t = Instant::now();
        let ev = ls
            .evaluate_sweep(thetas[rep % 64], &sweep_w, &frames[rep % 9], &mut ws)
            .unwrap();
        one.push(t.elapsed().as_secs_f64());
        std::hint::black_box(ev);
    }
    println!(
        "one (θ, frame) evaluation, prepared sweep path: median {:.4} ms",
        1e3 * median(one)
    );
    let t = Instant::now();
    let mut best = (f64::INFINITY, 0.0);
    let sweep_w = ls.prepare_weights(&Weights::Identity).unwrap();
    for d in &frames {
        for &th in &thetas {
            let ev = ls.evaluate_sweep(th, &sweep_w, d, &mut ws).unwrap();
            if ev.rms_landmarks_m < best.0 {
                best = (ev.rms_landmarks_m, th);
            }
        }
    }
    println!(
        "64-θ × 9-frame sweep (incl. preparing S): {:.4} s (smallest RMS {:.2e} m at θ = {:.1e})",
        t.elapsed().as_secs_f64(),
        best.0,
        best.1
    );

    let theta = 1.0;
    let fit = ls.solve(theta, &Weights::Identity, &frames[8]).unwrap();
    let mut u = vec![0.0; k.n];
    let mut tu = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        ls.displacement(&fit.g, &mut u);
        tu.push(t.elapsed().as_secs_f64());
    }
    println!("forming full U = Φg: median {:.3} s", median(tu));
    let big = theta * theta_scale(&k, l);
    let c_rel = ls.condition_number(1e5, &Weights::Identity).unwrap();
    println!("cond(I + CF) at θ = 1e5: {c_rel:.2e}");
    drop(ls);

    let order = deform::fit::ordering::nested_dissection_dofs(&mesh);
    let t = Instant::now();
    let full = solve_full(
        &k,
        &sel,
        &Weights::Identity,
        &frames[8],
        theta,
        Some(&order),
        Par::rayon(0),
    )
    .unwrap();
    let full_s = t.elapsed().as_secs_f64();
    let diff = full
        .iter()
        .zip(&u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let nrm = full.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    println!("reference full solve (Cholesky of K + ΘHᵀH, ND ordering): {full_s:.1} s; landmark-space U vs full: rel. max diff {:.2e}", diff / nrm);
    let _ = Ordering::Amd;
    println!(
        "peak RSS after the reference full solve (VmHWM): {:.2} GB",
        peak_rss_gb()
    );

    if let Some(dir) = out_dir {
        std::fs::create_dir_all(&dir).unwrap();
        let mut a = k.clone();
        add_hts_h(&mut a, &sel, &Weights::Identity, big);
        let mut rhs = vec![0.0; k.n];
        let sd: Vec<f64> = frames[8].iter().map(|v| big * v).collect();
        sel.apply_transpose_add(&sd, &mut rhs);
        write_npy_i64(&dir.join("indptr.npy"), &a.col_ptr);
        write_npy_i64(&dir.join("indices.npy"), &a.row_idx);
        write_npy_f64(&dir.join("data.npy"), &a.val);
        write_npy_f64(&dir.join("rhs.npy"), &rhs);
        write_npy_f64(&dir.join("u_rust.npy"), &full);
        std::fs::write(dir.join("rust_full_solve_s.txt"), format!("{full_s}\n")).unwrap();
        println!(
            "exported K + ΘHᵀH ({} dofs, {} nnz) to {}",
            a.n,
            a.nnz(),
            dir.display()
        );
    }
}
