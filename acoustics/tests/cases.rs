//! FEM vs the tests' own analytic series on two cheap validation cases (the full-size
//! ones, ka = 2…10 at default resolution, are in examples/cases.rs and BENCHMARKS.md).
mod common;
use acoustics::cases::{gain_db, mainlobe_direction, rms_db_error, run_case, Case, CaseSettings};
use common::series;

fn check(case: Case, ka: f64, ppw: f64, top_deg: usize, bar_db: f64) -> f64 {
    let deg: Vec<f64> = (0..=top_deg / 5).map(|i| 5.0 * i as f64).collect();
    let rad: Vec<f64> = deg.iter().map(|d| d.to_radians()).collect();
    let s = CaseSettings {
        ppw,
        ..Default::default()
    };
    let r = run_case(case, ka, &rad, &s, &mut |_, _| {}).unwrap();
    let fem = gain_db(&r.far_field.iter().map(|v| v.norm()).collect::<Vec<_>>());
    let ana = gain_db(
        &rad.iter()
            .map(|&t| match case {
                Case::Piston => series::piston(ka, t),
                Case::SphereMonopole { r0_over_a } => {
                    series::sphere_monopole(ka, r0_over_a, t).norm()
                }
                Case::SphereCap { half_angle_rad } => {
                    series::sphere_cap(ka, half_angle_rad, t).norm()
                }
            })
            .collect::<Vec<_>>(),
    );
    let rms = rms_db_error(&ana, &fem, -20.0);
    eprintln!(
        "{case:?} ka {ka} ppw {ppw}: rms {rms:.3} dB, {} unknowns, {} iterations",
        r.info.unknowns, r.info.iterations
    );
    assert!(rms <= bar_db, "{case:?} ka {ka}: rms {rms} dB");
    mainlobe_direction(&deg, &fem) - mainlobe_direction(&deg, &ana)
}

#[test]
fn baffled_piston_ka3() {
    let ml = check(Case::Piston, 3.0, 10.0, 90, 0.5);
    assert!(ml.abs() <= 2.0, "mainlobe {ml}°");
}

#[test]
fn sphere_monopole_ka1() {
    check(Case::SphereMonopole { r0_over_a: 1.5 }, 1.0, 10.0, 180, 0.5);
}

#[test]
fn cap_ka2() {
    let ml = check(
        Case::SphereCap {
            half_angle_rad: 30f64.to_radians(),
        },
        2.0,
        10.0,
        180,
        0.5,
    );
    assert!(ml.abs() <= 2.0, "mainlobe {ml}°");
}
