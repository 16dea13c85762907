//! Quality-measure tests: curvature against analytic spheres and cylinders (smooth
//! meshes and voxelised marching surfaces), Taubin smoothing, matching RMS by hand
//! (the stretching energy's tests are `stretching_tests.rs`).

use super::curvature::exp_nonpositive_in_place;
#[cfg(target_arch = "x86_64")]
use super::curvature::has_avx2_fma;
use super::*;
use crate::surface::tests::voxel_ball;
use crate::surface::{marching_surface, MarchingParams, TriSurface};
use crate::volume::{Volume, TISSUE};
use nalgebra::Vector3;
use std::collections::HashMap;

/// Subdivided icosahedron on a sphere of radius `r`, outward triangles.
fn icosphere(r: f64, levels: usize) -> TriSurface {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| <[f64; 3]>::from(Vector3::from(*p) * (1.0 / Vector3::from(*p).norm())))
    .collect();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut nf = Vec::new();
        for tri in &f {
            let m: [usize; 3] = std::array::from_fn(|k| {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let p = <[f64; 3]>::from((Vector3::from(v[a]) + Vector3::from(v[b])) * (0.5));
                    v.push(<[f64; 3]>::from(
                        Vector3::from(p) * (1.0 / Vector3::from(p).norm()),
                    ));
                    v.len() - 1
                })
            });
            nf.push([tri[0], m[0], m[2]]);
            nf.push([tri[1], m[1], m[0]]);
            nf.push([tri[2], m[2], m[1]]);
            nf.push(m);
        }
        f = nf;
    }
    let mut s = TriSurface {
        vertices: v
            .iter()
            .map(|p| <[f64; 3]>::from(Vector3::from(*p) * (r)))
            .collect(),
        triangles: f,
    };
    for t in s.triangles.iter_mut() {
        let n = <[f64; 3]>::from(
            (Vector3::from(s.vertices[t[1]]) - Vector3::from(s.vertices[t[0]]))
                .cross(&(Vector3::from(s.vertices[t[2]]) - Vector3::from(s.vertices[t[0]]))),
        );
        if Vector3::from(n).dot(&Vector3::from(s.vertices[t[0]])) < 0.0 {
            t.swap(1, 2);
        }
    }
    s
}

#[test]
fn batched_exp_matches_libm_to_a_few_ulp() {
    let mut xs: Vec<f64> = (0..200_001)
        .map(|i| -708.0 * i as f64 / 200_000.0)
        .collect();
    xs.extend([0.0, -1e-300, -0.5 * std::f64::consts::LN_2, -1e-8]);
    let mut e = xs.clone();
    exp_nonpositive_in_place(&mut e);
    let worst = xs
        .iter()
        .zip(&e)
        .map(|(x, y)| (y / x.exp() - 1.0).abs())
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-15, "max relative error {worst:e}");
    let mut odd = [-800.0, 1.0, f64::NAN];
    exp_nonpositive_in_place(&mut odd);
    assert_eq!(odd[0], 0.0);
    assert!(odd[1].is_nan() && odd[2].is_nan());
}

#[test]
/// On a smooth sphere the cubic fit's only error is truncation (the sphere's quartic
/// term), O((ρ/R)²) for a neighbourhood of size ρ: it must fall ≈ 4× per refinement.
fn smooth_sphere_curvature_is_one_over_r() {
    let r = 0.01;
    let worst: Vec<f64> = [3, 4, 5]
        .iter()
        .map(|&lv| {
            let s = icosphere(r, lv);
            let c = curvature(&s, Neighbourhood::Rings(3)).unwrap();
            assert_eq!(c.undefined, 0);
            c.k_max
                .iter()
                .chain(&c.k_min)
                .map(|k| (k * r - 1.0).abs())
                .fold(0.0f64, f64::max)
        })
        .collect();
    eprintln!("icosphere levels 3, 4, 5: worst relative curvature error {worst:?}");
    assert!(worst[0] / worst[1] > 3.0 && worst[1] / worst[2] > 3.0 && worst[2] < 2e-3);
}

/// The sampled mean k_max over every vertex is the full mean bit for bit, and over every
/// 4th vertex of a voxel ball's surface it stays within 2 % of it (the estimate the
/// fit's curvature measure uses on large surfaces).
/// The AVX2 + FMA copy of the per-vertex fit returns the very same bits as the
/// portable one (same operations, same order), on a voxel ball with a wavy deformation
/// and for both polynomial degrees.
#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_curvature_is_bit_identical_to_the_portable_fit() {
    if !has_avx2_fma() {
        eprintln!("SKIPPED: this CPU has no AVX2 + FMA");
        return;
    }
    let (vol, _) = voxel_ball(10.0, 1e-4);
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    let moved: Vec<[f64; 3]> = s
        .vertices
        .iter()
        .map(|p| [p[0] + 2e-5 * (3e3 * p[1]).sin(), p[1], p[2] * 1.1])
        .collect();
    for degree in [3, 4] {
        let params = CurvatureParams {
            degree,
            ..CurvatureParams::default()
        };
        let stencil = CurvatureStencil::with_params(&s, params).unwrap();
        let mut defined = 0;
        for v in 0..moved.len() {
            let portable = stencil.vertex_curvature(&moved, v);
            // SAFETY: AVX2 and FMA checked above.
            let wide = unsafe { stencil.vertex_curvature_avx2(&moved, v) };
            assert_eq!(portable.0.to_bits(), wide.0.to_bits(), "vertex {v}");
            assert_eq!(portable.1.to_bits(), wide.1.to_bits(), "vertex {v}");
            defined += portable.0.is_finite() as usize;
        }
        assert!(defined > moved.len() / 2, "{defined} of {}", moved.len());
    }
}

#[test]
fn sampled_mean_curvature_matches_the_full_mean() {
    let (vol, _) = voxel_ball(20.0, 1e-4);
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    let stencil = CurvatureStencil::new(&s, Neighbourhood::default()).unwrap();
    let full = stencil.evaluate(&s.vertices).unwrap().mean_k_max;
    let all: Vec<usize> = (0..s.vertices.len()).collect();
    assert_eq!(stencil.mean_k_max_at(&s.vertices, &all).unwrap(), full);
    let every_4th: Vec<usize> = (0..s.vertices.len()).step_by(4).collect();
    let sampled = stencil.mean_k_max_at(&s.vertices, &every_4th).unwrap();
    eprintln!(
        "mean k_max: all {} vertices {full:.4}, every 4th {sampled:.4}",
        all.len()
    );
    assert!((sampled / full - 1.0).abs() < 0.02, "{sampled} vs {full}");
    assert!(stencil.mean_k_max_at(&s.vertices, &[all.len()]).is_err());
}

/// (mean relative error of mean k_max, per-vertex RMS relative error of k_max, vertex
/// count) on the marching surface (σ voxels) of a voxel ball of R = `rh` voxels.
fn ball_errors(
    rh: f64,
    mp: &MarchingParams,
    params: impl Fn(f64) -> CurvatureParams,
) -> (f64, f64, usize) {
    let h = 1e-4;
    let (vol, _) = voxel_ball(rh, h);
    let s = marching_surface(&vol, mp).unwrap();
    let r = rh * h;
    let c = curvature_with(&s, params(r)).unwrap();
    let ok: Vec<f64> = c.k_max.iter().copied().filter(|k| k.is_finite()).collect();
    let rms = (ok.iter().map(|k| (k * r - 1.0).powi(2)).sum::<f64>() / ok.len() as f64).sqrt();
    let hs: Vec<f64> = c
        .k_max
        .iter()
        .zip(&c.k_min)
        .filter(|(a, _)| a.is_finite())
        .map(|(a, b)| 0.5 * (a + b))
        .collect();
    let mean_h = hs.iter().sum::<f64>() / hs.len() as f64;
    eprintln!("    (mean H error {:+.2} %)", 100.0 * (mean_h * r - 1.0));
    (c.mean_k_max * r - 1.0, rms, s.vertices.len())
}

/// The surface of the smoothed measure: σ = 2.5 voxels with the blur correction.
fn corrected_surface() -> MarchingParams {
    MarchingParams {
        smoothing_sigma_voxels: 2.5,
        blur_correction: true,
        ..Default::default()
    }
}

/// The wide fit: radius `f·R`, flat-ish weights (width = the radius), degree `deg`.
fn wide(f: f64, r: f64, deg: usize) -> CurvatureParams {
    CurvatureParams {
        neighbourhood: Neighbourhood::Radius(f * r),
        weight_width: 1.0,
        degree: deg,
        ..CurvatureParams::thesis()
    }
}

/// Issue 4 goal: voxelised spheres R/h = 10, 20, 40; mean k_max within 3 % of 1/R.
///
/// Met by one measure of fixed physical radius ρ = 0.7 R: the σ = 2.5 blur-corrected
/// surface, weights of width ρ, quartic fit. Refining the voxels at fixed R and ρ is the
/// same as these balls at fixed h (the geometry scales). Measured (BENCHMARKS.md), mean
/// k_max error / per-vertex RMS of k_max / mean H error, R/h = 10 / 20 / 40:
/// +2.4 / +2.2 / −0.5 %, 7.0 / 5.8 / 2.2 %, −2.0 / −1.4 / −1.3 %. Narrower fits miss:
/// radius 0.5 R quartic +3.9 / +4.9 / +1.5 %; radius 0.3 R cubic +5.2 / +6.4 / +3.4 %;
/// the thesis 3-ring on the default surface +39 / +74 / +119 %. The bias that the wider
/// fit averages away is that of κ_max = H + |κ₁ − κ₂|/2 from the noise in the anisotropy
/// |κ₁ − κ₂| (its mean is ≈ 0.9 × its RMS for unbiased noise), the noise coming from
/// the voxel terraces (width ~√(R h)) that survive the smoothing.
///
/// Ignored in CI: at R/h = 40 the 0.7 R neighbour lists hold ≈ 1.2 G entries (9.2 GB,
/// 211 s for the whole `bench_curvature` example in release). Run with
/// `cargo test --release -p deform --lib voxel_sphere_mean_curvature_within_3_percent
/// -- --ignored`; `voxel_sphere_achieved_accuracy` asserts R/h = 10 in CI.
#[test]
#[ignore]
fn voxel_sphere_mean_curvature_within_3_percent() {
    for rh in [10.0, 20.0, 40.0] {
        let (mean, rms, nv) = ball_errors(rh, &corrected_surface(), |r| wide(0.7, r, 4));
        eprintln!(
            "ball R/h = {rh}: {nv} vertices, mean k_max error {:+.2} %, per-vertex RMS {:.2} %",
            100.0 * mean,
            100.0 * rms
        );
        assert!(mean.abs() < 0.03, "R/h = {rh}: mean error {mean}");
    }
}

/// The measure of `voxel_sphere_mean_curvature_within_3_percent` (σ = 2.5 blur-corrected
/// surface, radius 0.7 R, width-ρ weights, quartic) on the R/h = 10 voxel ball, checked
/// against 1/R: measured mean k_max +2.4 %, per-vertex RMS 7.0 %. The narrower 0.5 R fit
/// gives +3.9 % / 8.7 % (also asserted, as the reason for the wider radius), and the
/// thesis 3-ring on the default surface +39 % / 60 %.
#[test]
fn voxel_sphere_achieved_accuracy() {
    let (mean, rms, nv) = ball_errors(10.0, &corrected_surface(), |r| wide(0.7, r, 4));
    eprintln!(
        "ball R/h = 10 (σ 2.5 corrected, radius 0.7 R, quartic): {nv} vertices, mean k_max \
         error {:+.2} %, per-vertex RMS {:.2} %",
        100.0 * mean,
        100.0 * rms
    );
    assert!(mean.abs() < 0.03, "mean k_max error {mean}");
    assert!(rms < 0.08, "per-vertex RMS {rms}");
    let (m5, _, _) = ball_errors(10.0, &corrected_surface(), |r| wide(0.5, r, 4));
    assert!(
        m5 > 0.03,
        "the 0.5 R fit's bias is documented as ≈ +3.9 %: {m5}"
    );
    let (m3, r3, _) = ball_errors(10.0, &MarchingParams::default(), |_| {
        CurvatureParams::thesis()
    });
    eprintln!(
        "ball R/h = 10 (default surface, thesis 3-ring): mean k_max error {:+.2} %, per-vertex RMS {:.2} %",
        100.0 * m3,
        100.0 * r3
    );
    assert!(
        m3 > 0.3,
        "the thesis measure's bias is documented as ≈ +39 %: {m3}"
    );
}

/// The blur correction puts the ½ level set of a σ = 2 smoothed voxel ball back on the
/// ball: uncorrected it sits ≈ (σh)²/R inside (0.4 h at R = 10 h).
#[test]
fn blur_correction_restores_the_radius() {
    let (rh, h) = (10.0, 1e-4);
    let (vol, c) = voxel_ball(rh, h);
    let mean_r = |mp: &MarchingParams| {
        let s = marching_surface(&vol, mp).unwrap();
        s.vertices
            .iter()
            .map(|p| (Vector3::from(*p) - Vector3::from(c)).norm())
            .sum::<f64>()
            / s.vertices.len() as f64
            / h
    };
    let plain = mean_r(&MarchingParams {
        smoothing_sigma_voxels: 2.0,
        ..Default::default()
    });
    let corr = mean_r(&MarchingParams {
        smoothing_sigma_voxels: 2.0,
        blur_correction: true,
        ..Default::default()
    });
    eprintln!("σ = 2 voxel ball R = 10 h: mean radius {plain:.4} h plain, {corr:.4} h corrected");
    assert!((plain - (rh - 4.0 / rh)).abs() < 0.1, "{plain}");
    assert!((corr - rh).abs() < 0.05, "{corr}");
}

/// Voxelised cylinder of R/h = 10, middle third: (mean k_max·R, mean k_min·R,
/// per-vertex RMS of k_max·R − 1).
fn cylinder_curvatures(
    mp: &MarchingParams,
    params: impl Fn(f64) -> CurvatureParams,
) -> (f64, f64, f64) {
    let (rh, h) = (10.0, 1e-4);
    let n = 2 * rh as usize + 12;
    let nz = 6 * rh as usize;
    let mut v = Volume::new([n, n, nz], h, [0.0; 3]).unwrap();
    let c = n as f64 * h / 2.0;
    for k in 0..nz {
        for j in 0..n {
            for i in 0..n {
                let p = v.voxel_centre([i, j, k]);
                if ((p[0] - c).powi(2) + (p[1] - c).powi(2)).sqrt() <= rh * h {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    let s = marching_surface(&v, mp).unwrap();
    let r = rh * h;
    let cu = curvature_with(&s, params(r)).unwrap();
    let zc = nz as f64 * h / 2.0;
    let mid: Vec<usize> = (0..s.vertices.len())
        .filter(|&i| (s.vertices[i][2] - zc).abs() < nz as f64 * h / 6.0 && cu.k_max[i].is_finite())
        .collect();
    let m = mid.len() as f64;
    let kmax = mid.iter().map(|&i| cu.k_max[i]).sum::<f64>() / m * r;
    let kmin = mid.iter().map(|&i| cu.k_min[i]).sum::<f64>() / m * r;
    let rms = (mid
        .iter()
        .map(|&i| (cu.k_max[i] * r - 1.0).powi(2))
        .sum::<f64>()
        / m)
        .sqrt();
    eprintln!(
        "cylinder R/h = {rh}: mean k_max·R = {kmax:.4}, mean k_min·R = {kmin:+.4}, per-vertex RMS of k_max {:.2} % ({} vertices)",
        100.0 * rms,
        mid.len()
    );
    (kmax, kmin, rms)
}

/// Issue 4: voxelised cylinder, k_max within 3 % of 1/R and |k_min| < 0.03/R, with the
/// smoothed measure (σ = 2.5 blur-corrected surface, width-ρ weights, quartic) at
/// radius 0.5 R and at the 0.7 R of the sphere goal. Measured at R/h = 10, radius 0.5 R:
/// k_max·R = 0.988, k_min·R = +0.001, per-vertex RMS 24.6 %; the thesis 3-ring on the
/// default surface: 1.033 / −0.021, RMS 95 % (printed).
/// On a cylinder the true anisotropy is large, so per-vertex noise does not bias
/// κ_max to first order, unlike on a sphere (see
/// `voxel_sphere_mean_curvature_within_3_percent`).
#[test]
fn voxel_cylinder_curvatures() {
    for fraction in [0.5, 0.7] {
        let (kmax, kmin, _) = cylinder_curvatures(&corrected_surface(), |r| wide(fraction, r, 4));
        assert!(
            (kmax - 1.0).abs() < 0.03,
            "radius {fraction} R: k_max R = {kmax}"
        );
        assert!(kmin.abs() < 0.03, "radius {fraction} R: k_min R = {kmin}");
    }
    let _ = cylinder_curvatures(&MarchingParams::default(), |_| CurvatureParams::thesis());
}

/// Taubin λ|μ pre-smoothing is a fixed linear operator of the positions (so it can be
/// applied to every deformed shape) and does not shrink: on a noisy sphere it removes
/// most of the noise (measured radial s.d. 5.8e-3 → 1.6e-3 R) while the enclosed volume
/// stays within 0.5 % (measured +0.28 %), where plain umbrella
/// smoothing (40 λ-only steps) shrinks it by several %.
#[test]
fn taubin_is_linear_and_volume_preserving() {
    let r = 0.01;
    let mut s = icosphere(r, 4);
    for (i, p) in s.vertices.iter_mut().enumerate() {
        let f = 1.0 + 0.01 * (((i * 7919) % 101) as f64 / 50.0 - 1.0);
        *p = <[f64; 3]>::from(Vector3::from(*p) * (f));
    }
    let volume = |v: &[[f64; 3]]| {
        s.triangles
            .iter()
            .map(|t| {
                Vector3::from(v[t[0]]).dot(&Vector3::from(v[t[1]]).cross(&Vector3::from(v[t[2]])))
                    / 6.0
            })
            .sum::<f64>()
    };
    let v0 = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let adj = s.vertex_neighbours();
    let t = Taubin {
        iterations: 20,
        ..Taubin::NONE
    };
    let sm = taubin_apply(&adj, &s.vertices, t);
    let lap: Vec<[f64; 3]> = {
        let mut p = s.vertices.clone();
        for _ in 0..40 {
            p = (0..p.len())
                .map(|v| {
                    let m = adj[v].iter().fold([0.0; 3], |a, &j| {
                        <[f64; 3]>::from(Vector3::from(a) + Vector3::from(p[j]))
                    });
                    let m = <[f64; 3]>::from(Vector3::from(m) * (1.0 / adj[v].len() as f64));
                    <[f64; 3]>::from((Vector3::from(p[v]) * (0.5)) + (Vector3::from(m) * (0.5)))
                })
                .collect();
        }
        p
    };
    let rad_sd = |v: &[[f64; 3]]| {
        let rs: Vec<f64> = v.iter().map(|p| Vector3::from(*p).norm()).collect();
        let m = rs.iter().sum::<f64>() / rs.len() as f64;
        (rs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / rs.len() as f64).sqrt() / r
    };
    let (dv_t, dv_l) = (volume(&sm) / v0 - 1.0, volume(&lap) / v0 - 1.0);
    eprintln!(
        "noisy sphere: radial s.d. {:.2e} → {:.2e} (Taubin 20); volume change Taubin {:+.3} %, λ-only {:+.3} %",
        rad_sd(&s.vertices),
        rad_sd(&sm),
        100.0 * dv_t,
        100.0 * dv_l
    );
    assert!(rad_sd(&sm) < 0.3 * rad_sd(&s.vertices));
    assert!(dv_t.abs() < 5e-3 && dv_l < -0.02, "{dv_t} {dv_l}");
    // Linearity: T(a x + b y) = a T(x) + b T(y).
    let y: Vec<[f64; 3]> = s
        .vertices
        .iter()
        .map(|p| [p[1], -p[2], 2.0 * p[0]])
        .collect();
    let comb: Vec<[f64; 3]> = s
        .vertices
        .iter()
        .zip(&y)
        .map(|(a, b)| <[f64; 3]>::from((Vector3::from(*a) * (0.7)) + (Vector3::from(*b) * (-1.3))))
        .collect();
    let (tx, ty, tc) = (sm, taubin_apply(&adj, &y, t), taubin_apply(&adj, &comb, t));
    for v in 0..tc.len() {
        let want =
            <[f64; 3]>::from((Vector3::from(tx[v]) * (0.7)) + (Vector3::from(ty[v]) * (-1.3)));
        assert!(
            (Vector3::from(tc[v]) - Vector3::from(want)).norm() < 1e-15,
            "{v}"
        );
    }
    // The stencil applies the same operator before the fit.
    let st = CurvatureStencil::with_params(
        &s,
        CurvatureParams {
            taubin: t,
            ..CurvatureParams::thesis()
        },
    )
    .unwrap();
    assert_eq!(st.smoothed_positions(&s.vertices), tx);
}

/// The quartic fit on a smooth sphere removes the truncation error of the cubic over a
/// wide neighbourhood (radius 0.5 R, width-ρ weights): measured 4.7e-2 → 2.9e-3.
#[test]
fn quartic_fit_on_smooth_sphere() {
    let r = 0.01;
    let s = icosphere(r, 4);
    let err = |deg| (curvature_with(&s, wide(0.5, r, deg)).unwrap().mean_k_max * r - 1.0).abs();
    let (e3, e4) = (err(3), err(4));
    eprintln!("icosphere, radius 0.5 R: mean k_max error cubic {e3:.2e}, quartic {e4:.2e}");
    assert!(e4 < 5e-3 && e4 < 0.1 * e3, "{e3} {e4}");
}

/// Fixed-radius neighbourhood on a smooth sphere: truncation error O((r/R)²), so
/// halving the radius must cut the error ≈ 4×.
#[test]
fn radius_neighbourhood_on_smooth_sphere() {
    let r = 0.01;
    let s = icosphere(r, 5);
    let e: Vec<f64> = [0.3, 0.15]
        .iter()
        .map(|f| {
            (curvature(&s, Neighbourhood::Radius(f * r))
                .unwrap()
                .mean_k_max
                * r
                - 1.0)
                .abs()
        })
        .collect();
    eprintln!("icosphere radius 0.3R, 0.15R: mean k_max error {e:?}");
    assert!(e[0] / e[1] > 3.0 && e[0] < 1e-2, "{e:?}");
}

#[test]
fn matching_rms_by_hand() {
    // Two landmarks, errors (3,4,0) and (0,0,0): RMS = sqrt(25/2).
    let hu = [3.0, 4.0, 0.0, 1.0, 1.0, 1.0];
    let d = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    assert!((matching_rms(&hu, &d).unwrap() - (12.5f64).sqrt()).abs() < 1e-15);
    assert!(matching_rms(&hu, &d[..3]).is_err());
}

/// The stencils alone, without the voxel terraces: the marching surface of voxel balls
/// R/h = 10 and 40 lies within 0.1 h (SD) of its mean radius (measured 0.061 h and
/// 0.070 h), and with its vertices projected exactly onto the sphere both the thesis
/// 3-ring and the radius-0.3 R fit give k_max within 1 % of 1/R, mean and per-vertex RMS
/// (measured +0.49 % / 0.57 % and +0.78 % / 0.79 % at R/h = 10, +0.03 % / 0.03 % and
/// +0.74 % / 0.74 % at 40): the errors of `voxel_sphere_achieved_accuracy` come from the
/// surface, not from the fit. Ignored in CI (115 s, the radius fit at R/h = 40); run with
/// `cargo test -p deform --lib curvature_projected_ball_diagnostic -- --ignored`. The
/// survey over surfaces and measures that sat beside it is the `curvature_survey` example.
#[test]
#[ignore]
fn curvature_projected_ball_diagnostic() {
    for rh in [10.0, 40.0] {
        let h = 1e-4;
        let (vol, c) = voxel_ball(rh, h);
        let mut s = marching_surface(&vol, &MarchingParams::default()).unwrap();
        let radial: Vec<f64> = s
            .vertices
            .iter()
            .map(|p| (Vector3::from(*p) - Vector3::from(c)).norm())
            .collect();
        let mean_r = radial.iter().sum::<f64>() / radial.len() as f64;
        let sd =
            (radial.iter().map(|r| (r - mean_r).powi(2)).sum::<f64>() / radial.len() as f64).sqrt();
        eprintln!(
            "R/h={rh}: radial mean {:.4} h, sd {:.4} h",
            mean_r / h,
            sd / h
        );
        assert!(sd < 0.1 * h, "R/h = {rh}: radial SD {} h", sd / h);
        let r = rh * h;
        for v in s.vertices.iter_mut() {
            let d = <[f64; 3]>::from(Vector3::from(*v) - Vector3::from(c));
            *v = <[f64; 3]>::from(
                Vector3::from(c) + (Vector3::from(d) * (r / Vector3::from(d).norm())),
            );
        }
        for nb in [Neighbourhood::Rings(3), Neighbourhood::Radius(0.3 * r)] {
            let cu = curvature(&s, nb).unwrap();
            let ok: Vec<f64> = cu.k_max.iter().copied().filter(|k| k.is_finite()).collect();
            let rms =
                (ok.iter().map(|k| (k * r - 1.0).powi(2)).sum::<f64>() / ok.len() as f64).sqrt();
            let mean = cu.mean_k_max * r - 1.0;
            eprintln!(
                "  projected exactly, {nb:?}: mean {:+.3} %, rms {:.3} %, {} undefined",
                100.0 * mean,
                100.0 * rms,
                cu.undefined
            );
            assert!(
                mean.abs() < 0.01 && rms < 0.01,
                "R/h = {rh}, {nb:?}: mean {mean}, rms {rms}"
            );
            assert!(
                ok.len() > cu.k_max.len() * 9 / 10,
                "R/h = {rh}: {} undefined",
                cu.undefined
            );
        }
    }
}
