//! Benchmark (issue 4): curvature on a ~100 k-vertex marching surface, plus surface
//! extraction, embedding and K_srf assembly, and a per-vertex accuracy table on voxel
//! balls. `cargo run --release -p deform --example bench_curvature [runs]`
mod common;
use deform::mesh::HexMesh;
use deform::quality::{
    curvature_with, surface_stiffness_of, CurvatureParams, CurvatureStencil, Neighbourhood, Taubin,
};
use deform::surface::{boundary_triangles, marching_surface, Embedding, MarchingParams};
use pinna_util::median;
use std::time::Instant;

fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let h = 1e-4;
    let vol = common::voxel_ball(42.0, h);
    let t = Instant::now();
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    let t_mc = t.elapsed().as_secs_f64();
    println!(
        "voxel ball R/h = 42: {} vertices, {} triangles; marching surface {:.3} s",
        s.vertices.len(),
        s.triangles.len(),
        t_mc
    );
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let t = Instant::now();
    let emb = Embedding::new(&s.vertices, &vol, &mesh).unwrap();
    println!(
        "embedding {} vertices: {:.3} s",
        emb.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let q = boundary_triangles(&mesh, |_| true);
    let k = surface_stiffness_of(&q, mesh.nodes.len()).unwrap();
    println!(
        "K_srf on {} boundary triangles ({} dofs, nnz {}): {:.3} s",
        q.surface.triangles.len(),
        k.n,
        k.val.len(),
        t.elapsed().as_secs_f64()
    );
    let thesis = CurvatureParams::thesis();
    let wide = |r: f64, degree: usize| CurvatureParams {
        neighbourhood: Neighbourhood::Radius(r),
        weight_width: 1.0,
        degree,
        ..thesis
    };
    let timed: [(&str, CurvatureParams); 4] = [
        ("3-ring (thesis)", thesis),
        (
            "3-ring + Taubin 20",
            CurvatureParams {
                taubin: Taubin {
                    iterations: 20,
                    ..Taubin::NONE
                },
                ..thesis
            },
        ),
        (
            "radius 3 voxels (thesis weights)",
            CurvatureParams {
                neighbourhood: Neighbourhood::Radius(3e-4),
                ..thesis
            },
        ),
        ("radius 3 voxels, width-ρ weights, quartic", wide(3e-4, 4)),
    ];
    for (name, params) in timed {
        let (mut tb, mut te) = (Vec::new(), Vec::new());
        let mut mean = 0.0;
        for _ in 0..runs {
            let t = Instant::now();
            let st = CurvatureStencil::with_params(&s, params).unwrap();
            tb.push(t.elapsed().as_secs_f64());
            let t = Instant::now();
            let c = st.evaluate(&s.vertices).unwrap();
            te.push(t.elapsed().as_secs_f64());
            mean = c.mean_k_max;
        }
        println!("curvature {name}: stencil {:.3} s, evaluation {:.3} s, total {:.3} s (median of {runs}); mean k_max·R = {:.3}",
            median(tb.clone()), median(te.clone()), median(tb.iter().zip(&te).map(|(a, b)| a + b).collect()), mean * 42.0 * h);
    }
    let corrected = MarchingParams {
        smoothing_sigma_voxels: 2.5,
        blur_correction: true,
        ..Default::default()
    };
    let t = Instant::now();
    let sc = marching_surface(&vol, &corrected).unwrap();
    println!(
        "marching surface σ = 2.5 blur-corrected: {} vertices, {:.3} s",
        sc.vertices.len(),
        t.elapsed().as_secs_f64()
    );
    // Accuracy table on voxel balls.
    println!("| R/h | vertices | surface | measure | mean k_max error | per-vertex RMS of k_max | mean H error |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for rh in [10.0, 20.0, 40.0] {
        let vol = common::voxel_ball(rh, h);
        let r = rh * h;
        let mut rows: Vec<(&str, MarchingParams, &str, CurvatureParams)> = vec![
            (
                "σ = 1",
                MarchingParams::default(),
                "3-ring (thesis)",
                thesis,
            ),
            (
                "σ = 2.5 corrected",
                corrected,
                "radius 0.3 R, width-ρ, cubic",
                wide(0.3 * r, 3),
            ),
        ];
        // One family of wide quartic fits at every R/h; at R/h = 40 the 0.7 R neighbour
        // lists hold ≈ 1.2 G entries (≈ 9 GB).
        let quartic: &[(&str, f64)] = &[
            ("radius 0.3 R, width-ρ, quartic", 0.3),
            ("radius 0.5 R, width-ρ, quartic", 0.5),
            ("radius 0.7 R, width-ρ, quartic", 0.7),
        ];
        for &(name, fraction) in quartic {
            rows.push(("σ = 2.5 corrected", corrected, name, wide(fraction * r, 4)));
        }
        for (sname, mp, name, params) in rows {
            let s = marching_surface(&vol, &mp).unwrap();
            let c = curvature_with(&s, params).unwrap();
            let ok: Vec<(f64, f64)> = c
                .k_max
                .iter()
                .zip(&c.k_min)
                .filter(|(a, _)| a.is_finite())
                .map(|(a, b)| (*a, *b))
                .collect();
            let rms = (ok.iter().map(|(a, _)| (a * r - 1.0).powi(2)).sum::<f64>()
                / ok.len() as f64)
                .sqrt();
            let mh = ok.iter().map(|(a, b)| 0.5 * (a + b)).sum::<f64>() / ok.len() as f64;
            println!(
                "| {rh} | {} | {sname} | {name} | {:+.1} % | {:.1} % | {:+.1} % |",
                s.vertices.len(),
                100.0 * (c.mean_k_max * r - 1.0),
                100.0 * rms,
                100.0 * (mh * r - 1.0)
            );
        }
    }
}
