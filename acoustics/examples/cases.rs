//! FEM vs analytic for the validation cases.
//! `cargo run --release -p acoustics --example cases -- CASE KA PARAM PPW...`
//! CASE: piston | sphere-monopole | sphere-cap; PARAM: r0/a or cap degrees (ignored for piston).
#[path = "../tests/common/series.rs"]
mod series;
use acoustics::cases::{gain_db, mainlobe_direction, rms_db_error, run_case, Case, CaseSettings};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let name = a[0].as_str();
    let ka: f64 = a[1].parse().unwrap();
    let param: f64 = a[2].parse().unwrap();
    let ppws: Vec<f64> = a[3..].iter().map(|s| s.parse().unwrap()).collect();
    let case = match name {
        "piston" => Case::Piston,
        "sphere-monopole" => Case::SphereMonopole { r0_over_a: param },
        _ => Case::SphereCap {
            half_angle_rad: param.to_radians(),
        },
    };
    let top = if name == "piston" { 90 } else { 180 };
    let deg: Vec<f64> = (0..=top / 5).map(|i| 5.0 * i as f64).collect();
    let rad: Vec<f64> = deg.iter().map(|d| d.to_radians()).collect();
    let ana: Vec<f64> = rad
        .iter()
        .map(|&t| match case {
            Case::Piston => series::piston(ka, t),
            Case::SphereMonopole { r0_over_a } => series::sphere_monopole(ka, r0_over_a, t).norm(),
            Case::SphereCap { half_angle_rad } => series::sphere_cap(ka, half_angle_rad, t).norm(),
        })
        .collect();
    let ga = gain_db(&ana);
    for ppw in ppws {
        let mut s = CaseSettings {
            ppw,
            resolve_standoff: std::env::var("STANDOFF").is_ok(),
            ..Default::default()
        };
        if let Ok(m) = std::env::var("MARGIN") {
            s.margin_wavelengths = m.parse().unwrap();
        }
        if let Ok(m) = std::env::var("PMLW") {
            s.pml.min_wavelengths = m.parse().unwrap();
        }
        let r = run_case(case, ka, &rad, &s, &mut |_, _| {}).unwrap();
        let gf = gain_db(&r.far_field.iter().map(|v| v.norm()).collect::<Vec<_>>());
        let rms = rms_db_error(&ga, &gf, -20.0);
        let maxe = ga
            .iter()
            .zip(&gf)
            .filter(|(a, _)| **a > -20.0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let ml = mainlobe_direction(&deg, &gf) - mainlobe_direction(&deg, &ga);
        println!(
            "{name} ka {ka} param {param} ppw {ppw} cells {:?} unknowns {} iters {} levels {:?} setup {:.1}s solve {:.1}s total {:.1}s | rms {:.3} dB max {:.3} dB mainlobe {:.2} deg",
            r.cells, r.info.unknowns, r.info.iterations, r.info.level_unknowns, r.info.setup_seconds, r.info.solve_seconds, r.seconds, rms, maxe, ml
        );
        if std::env::var("VERBOSE").is_ok() {
            for i in 0..deg.len() {
                println!("  {:5.1} {:8.3} {:8.3}", deg[i], ga[i], gf[i]);
            }
        }
    }
}
