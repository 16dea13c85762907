//! Survey (not a check): per-vertex k_max errors against 1/R on voxel balls for several
//! marching surfaces and curvature measures. It was an ignored test that asserted
//! nothing; the checks are `voxel_sphere_achieved_accuracy` and
//! `voxel_sphere_mean_curvature_within_3_percent` in `deform/src/quality_tests.rs`.
//!
//! `SURVEY_RH=10,20 SURVEY_SURF=s1,c2.5 SURVEY_SPEC=r3,R0.3/w0.5/t10
//! cargo run --release -p deform --example curvature_survey`
//!
//! `SURVEY_SURF`: `sX` = marching surface smoothed with σ = X voxels, `cX` = the same
//! with the blur correction. `SURVEY_SPEC`: `NB[/wW][/tN][/mMU][/dD]` with `NB` = `rK`
//! (K rings), `hX` (radius X voxels of 0.1 mm) or `RX` (radius X·R); `w` weight width,
//! `t` Taubin pairs, `m` Taubin μ, `d` polynomial degree (other fields: the thesis measure).
mod common;
use deform::quality::{curvature_with, CurvatureParams, Neighbourhood};
use deform::surface::{marching_surface, MarchingParams};
use std::time::Instant;

const H: f64 = 1e-4;

fn parse_spec(spec: &str, r: f64) -> CurvatureParams {
    let mut p = CurvatureParams::thesis();
    for (i, tok) in spec.split('/').enumerate() {
        let v: f64 = tok[1..].parse().unwrap();
        match (i, &tok[..1]) {
            (0, "r") => p.neighbourhood = Neighbourhood::Rings(v as usize),
            (0, "h") => p.neighbourhood = Neighbourhood::Radius(v * H),
            (0, "R") => p.neighbourhood = Neighbourhood::Radius(v * r),
            (_, "w") => p.weight_width = v,
            (_, "t") => p.taubin.iterations = v as usize,
            (_, "m") => p.taubin.mu = v,
            (_, "d") => p.degree = v as usize,
            _ => panic!("bad spec {spec}"),
        }
    }
    p
}

fn list(key: &str, default: &str) -> Vec<String> {
    std::env::var(key)
        .unwrap_or(default.to_string())
        .split(',')
        .map(|x| x.to_string())
        .collect()
}

fn main() {
    let rhs: Vec<f64> = list("SURVEY_RH", "10,20")
        .iter()
        .map(|x| x.parse().unwrap())
        .collect();
    for surf in &list("SURVEY_SURF", "s1") {
        let mp = MarchingParams {
            smoothing_sigma_voxels: surf[1..].parse().unwrap(),
            blur_correction: surf.starts_with('c'),
            ..Default::default()
        };
        for spec in &list("SURVEY_SPEC", "r3,h3,R0.3") {
            for &rh in &rhs {
                let t = Instant::now();
                let s = marching_surface(&common::voxel_ball(rh, H), &mp).unwrap();
                let r = rh * H;
                let c = curvature_with(&s, parse_spec(spec, r)).unwrap();
                let ok: Vec<f64> = c.k_max.iter().copied().filter(|k| k.is_finite()).collect();
                let rms = (ok.iter().map(|k| (k * r - 1.0).powi(2)).sum::<f64>() / ok.len() as f64)
                    .sqrt();
                println!(
                    "σ={surf} {spec:16} R/h={rh:2}: nv {:6} mean {:+7.2} % rms {:7.2} % ({:.1} s)",
                    s.vertices.len(),
                    100.0 * (c.mean_k_max * r - 1.0),
                    100.0 * rms,
                    t.elapsed().as_secs_f64()
                );
            }
        }
    }
}
