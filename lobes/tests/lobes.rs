//! Lobes on synthetic maps with analytic answers (issue 6, "Must show").
//!
//! A von Mises–Fisher lobe D(x̂) = exp(κ(μ·x̂ − 1)) has its −3 dB contour at angle α from
//! μ with cos α = 1 + ln(10^(−3/20))/κ, so the mainlobe is a cap of solid angle
//! 2π(1 − cos α), and its total sensitivity is ∫_cap D dΩ = 2π(1 − 10^(−3/20))/κ.

use lobes::grid::{AzElGrid, Direction, SphericalGrid};
use lobes::healpix::HealpixGrid;
use lobes::lobe::{
    adjacent_overlaps, analyse, db_to_lin, find_lobes, total_sensitivity, Directivity, LobeParams,
};
use lobes::region::{connected_components, overlap, Region};
use lobes::LobesError;
use std::f64::consts::PI;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// κ so that the −`drop_db` contour lies at `alpha_deg` from the centre.
fn kappa_for(alpha_deg: f64, drop_db: f64) -> f64 {
    -(db_to_lin(-drop_db)).ln() / (1.0 - alpha_deg.to_radians().cos())
}

fn cap_area(alpha_deg: f64) -> f64 {
    2.0 * PI * (1.0 - alpha_deg.to_radians().cos())
}

fn vmf_map(g: &dyn SphericalGrid, lobes: &[(Direction, f64, f64)]) -> Vec<f64> {
    // max over lobes of level · exp(κ(μ·x − 1)): exact caps for every contour.
    let lobes: Vec<([f64; 3], f64, f64)> = lobes
        .iter()
        .map(|(d, k, l)| (d.to_unit(), *k, *l))
        .collect();
    (0..g.len())
        .map(|i| {
            let u = g.centre(i).to_unit();
            lobes
                .iter()
                .map(|(mu, k, l)| l * (k * (dot(*mu, u) - 1.0)).exp())
                .fold(0.0, f64::max)
        })
        .collect()
}

/// (relative error of the cell-sum area, of the contour-refined area, number of regions).
fn mainlobe_area_error(g: &dyn SphericalGrid, centre: Direction, alpha: f64) -> (f64, f64, usize) {
    let k = kappa_for(alpha, 3.0);
    let gains = vmf_map(g, &[(centre, k, 1.0)]);
    let w = g.solid_angles();
    let l = find_lobes(g, &w, &gains, &LobeParams::default(), 0).unwrap();
    // One region above −3 dB, and it is the mainlobe.
    let t = db_to_lin(-3.0);
    let mask: Vec<bool> = gains.iter().map(|&v| v >= t).collect();
    let n_regions = connected_components(g, &mask).unwrap().len();
    (
        (l.mainlobe_solid_angle - cap_area(alpha)) / cap_area(alpha),
        (l.mainlobe_solid_angle_refined - cap_area(alpha)) / cap_area(alpha),
        n_regions,
    )
}

#[test]
fn vmf_cap_area_within_1_percent_and_converging() {
    let centre = Direction::from_degrees(30.0, 10.0);
    let alpha = 20.0;
    let mut errs = Vec::new();
    let mut rerrs = Vec::new();
    for step in [4.0, 2.0, 1.0, 0.5] {
        let g = AzElGrid::with_step_degrees(step).unwrap();
        let (e, r, n) = mainlobe_area_error(&g, centre, alpha);
        assert_eq!(n, 1);
        errs.push(e.abs());
        rerrs.push(r.abs());
        eprintln!("azel {step}°: relative area error {e:+.3e} (cells), {r:+.3e} (refined)");
    }
    assert!(errs[3] < 0.01, "0.5° grid: {}", errs[3]);
    assert!(
        errs[3] < errs[0] / 4.0 && errs[2] < errs[0] / 2.0,
        "no convergence: {errs:?}"
    );
    assert!(
        rerrs[3] < 1e-3 && rerrs[3] < rerrs[0] / 4.0,
        "refined: {rerrs:?}"
    );
    let mut herrs = Vec::new();
    let mut hrerrs = Vec::new();
    for nside in [16, 32, 64, 128] {
        let g = HealpixGrid::new(nside).unwrap();
        let (e, r, n) = mainlobe_area_error(&g, centre, alpha);
        assert_eq!(n, 1);
        herrs.push(e.abs());
        hrerrs.push(r.abs());
        eprintln!("healpix {nside}: relative area error {e:+.3e} (cells), {r:+.3e} (refined)");
    }
    assert!(herrs[3] < 0.01, "nside 128: {}", herrs[3]);
    assert!(herrs[3] < herrs[0] / 4.0, "no convergence: {herrs:?}");
    assert!(
        hrerrs[3] < 1e-3 && hrerrs[3] < hrerrs[0] / 4.0,
        "refined: {hrerrs:?}"
    );
}

/// Lobes on a pole are concentric with the grid's rows (az/el) or rings (HEALPix near the
/// poles), so classifying cells by their centres moves the contour by up to half a row:
/// the cell-sum area error is bounded by half the area of one row of cells at the contour,
/// π sin α · Δθ (Δθ = 0.5° for the 0.5° grid, √(2/3)/nside rad between HEALPix polar
/// rings). The contour-refined area meets 1 % there too; lobes elsewhere (across the
/// azimuth seam) meet it with either. α = 15.3° puts the contour inside a row, not on an
/// edge.
#[test]
fn lobe_on_a_pole_and_across_the_seam_is_one_region() {
    let g = AzElGrid::with_step_degrees(0.5).unwrap();
    let h = HealpixGrid::new(128).unwrap();
    let alpha = 15.3f64;
    for (name, centre, pole) in [
        ("north pole", Direction::from_degrees(0.0, 90.0), true),
        ("south pole", Direction::from_degrees(77.0, -90.0), true),
        ("azimuth ±180°", Direction::from_degrees(180.0, 5.0), false),
        (
            "azimuth ±180° near the pole",
            Direction::from_degrees(-179.0, 70.0),
            false,
        ),
    ] {
        for (grid, dtheta) in [
            (&g as &dyn SphericalGrid, 0.5f64.to_radians()),
            (&h, (2.0f64 / 3.0).sqrt() / 128.0),
        ] {
            let (e, r, n) = mainlobe_area_error(grid, centre, alpha);
            let bound = if pole {
                PI * alpha.to_radians().sin() * dtheta / cap_area(alpha)
            } else {
                0.01
            };
            eprintln!(
                "{name} on {}: {n} region(s), relative area error {e:+.3e} (cells; bound {bound:.3e}), {r:+.3e} (refined)",
                grid.describe()
            );
            assert_eq!(n, 1, "{name} on {}", grid.describe());
            assert!(e.abs() <= bound, "{name} on {}: {e}", grid.describe());
            assert!(
                r.abs() <= 0.01,
                "{name} on {}: refined {r}",
                grid.describe()
            );
        }
    }
}

#[test]
fn two_lobes_give_mainlobe_sidelobe_and_dominant_sidelobe() {
    let g = AzElGrid::with_step_degrees(0.5).unwrap();
    let w = g.solid_angles();
    let a = Direction::from_degrees(0.0, 0.0);
    let b = Direction::from_degrees(120.0, 30.0);
    let c = Direction::from_degrees(-100.0, -40.0);
    let (alpha_a, alpha_b, alpha_c) = (15.0, 10.0, 12.0);
    let (lev_b, lev_c) = (db_to_lin(-6.0), db_to_lin(-9.0));
    let (ka, kb, kc) = (
        kappa_for(alpha_a, 3.0),
        kappa_for(alpha_b, 3.0),
        kappa_for(alpha_c, 3.0),
    );
    let gains: Vec<f64> = vmf_map(&g, &[(a, ka, 1.0), (b, kb, lev_b), (c, kc, lev_c)])
        .into_iter()
        .map(|v| 2.5 * v) // the normalisation must not matter
        .collect();
    let l = find_lobes(&g, &w, &gains, &LobeParams::default(), 0).unwrap();
    // Mainlobe.
    assert!(g.centre(l.peak_cell).angle_to(a) < 0.5f64.to_radians());
    let e_ml = l.mainlobe_solid_angle / cap_area(alpha_a) - 1.0;
    let t_ml = 2.0 * PI * (1.0 - db_to_lin(-3.0)) / ka;
    let e_tml = l.mainlobe_sensitivity / t_ml - 1.0;
    // Sidelobe region: A's −3..−15 dB ring, B above −9 dB of its peak, C above −6 dB.
    let cap_at = |k: f64, drop_db: f64| 2.0 * PI * (-(db_to_lin(-drop_db)).ln() / k);
    let sl_area = cap_at(ka, 15.0) - cap_at(ka, 3.0) + cap_at(kb, 9.0) + cap_at(kc, 6.0);
    let e_sl = l.sidelobe_solid_angle / sl_area - 1.0;
    // T_SL analytically: ∫ level·exp(κ(u−1)) over the caps.
    let sens = |k: f64, lev: f64, drop_db: f64| 2.0 * PI * lev * (1.0 - db_to_lin(-drop_db)) / k;
    let t_sl =
        (sens(ka, 1.0, 15.0) - sens(ka, 1.0, 3.0)) + sens(kb, lev_b, 9.0) + sens(kc, lev_c, 6.0);
    let e_tsl = l.sidelobe_sensitivity / t_sl - 1.0;
    // Dominant sidelobe: B, its own −3 dB cap.
    let d = l.dominant.as_ref().expect("a dominant sidelobe");
    assert!(g.centre(d.peak_cell).angle_to(b) < 0.5f64.to_radians());
    assert!((d.peak_gain - lev_b).abs() < 1e-3);
    let e_dom = d.solid_angle / cap_area(alpha_b) - 1.0;
    let e_dom_r = d.solid_angle_refined / cap_area(alpha_b) - 1.0;
    let e_ml_r = l.mainlobe_solid_angle_refined / cap_area(alpha_a) - 1.0;
    eprintln!(
        "relative errors: |ML| {e_ml:+.2e} (refined {e_ml_r:+.2e}), T_ML {e_tml:+.2e}, |SL| {e_sl:+.2e}, T_SL {e_tsl:+.2e}, |dominant| {e_dom:+.2e} (refined {e_dom_r:+.2e})"
    );
    for e in [e_ml, e_tml, e_sl, e_tsl, e_dom, e_ml_r, e_dom_r] {
        assert!(e.abs() < 0.01, "{e}");
    }
    // Dominant sidelobe region lies inside the sidelobe region, disjoint from the mainlobe.
    assert!(d
        .region
        .cells()
        .iter()
        .all(|&i| l.sidelobes.contains(i) && !l.mainlobe.contains(i)));
    // total_sensitivity agrees with the stored value.
    let t =
        total_sensitivity(&l.mainlobe, &gains, l.peak_gain, &w, Directivity::Amplitude).unwrap();
    assert!((t - l.mainlobe_sensitivity).abs() < 1e-12);
}

/// Area of the intersection of two caps of angular radii r1, r2 whose centres are d apart.
fn cap_intersection(r1: f64, r2: f64, d: f64) -> f64 {
    let a = ((d.cos() - r1.cos() * r2.cos()) / (r1.sin() * r2.sin())).acos();
    let b = ((r2.cos() - d.cos() * r1.cos()) / (d.sin() * r1.sin())).acos();
    let c = ((r1.cos() - d.cos() * r2.cos()) / (d.sin() * r2.sin())).acos();
    2.0 * (PI - a - r1.cos() * b - r2.cos() * c)
}

#[test]
fn overlaps_self_disjoint_and_rotated_cap() {
    let g = AzElGrid::with_step_degrees(0.5).unwrap();
    let w = g.solid_angles();
    let cap = |centre: Direction, r_deg: f64| {
        let u = centre.to_unit();
        let c = r_deg.to_radians().cos();
        Region::from_mask(
            &(0..g.len())
                .map(|i| dot(g.centre(i).to_unit(), u) >= c)
                .collect::<Vec<_>>(),
        )
    };
    let a = cap(Direction::from_degrees(10.0, 20.0), 20.0);
    assert_eq!(overlap(&a, &a, &w).unwrap(), 1.0);
    let far = cap(Direction::from_degrees(-170.0, -20.0), 20.0);
    assert_eq!(overlap(&a, &far, &w).unwrap(), 0.0);
    // Rotate the centre by γ along a great circle.
    for gamma in [5.0f64, 15.0, 30.0] {
        let b = cap(Direction::from_degrees(10.0 + gamma, 20.0), 20.0);
        let d = Direction::from_degrees(10.0, 20.0)
            .angle_to(Direction::from_degrees(10.0 + gamma, 20.0));
        let r = 20f64.to_radians();
        let i = cap_intersection(r, r, d);
        let want = i / (2.0 * cap_area(20.0) - i);
        let got = overlap(&a, &b, &w).unwrap();
        eprintln!("rotated by {gamma}° in azimuth: overlap {got:.5} analytic {want:.5}");
        assert!((got - want).abs() < 5e-3, "γ {gamma}: {got} vs {want}");
    }
}

#[test]
fn strong_sidelobes_and_adjacent_overlaps() {
    let g = AzElGrid::with_step_degrees(2.0).unwrap();
    let w = g.solid_angles();
    // 5 frequencies: a mainlobe that narrows, a wide sidelobe that moves.
    let mut gains = Vec::new();
    for f in 0..5 {
        let ml = (
            Direction::from_degrees(0.0, 0.0),
            kappa_for(12.0 - f as f64, 3.0),
            1.0,
        );
        let sl = (
            Direction::from_degrees(90.0 + 10.0 * f as f64, 0.0),
            kappa_for(40.0, 3.0),
            db_to_lin(-4.0),
        );
        gains.extend(vmf_map(&g, &[ml, sl]));
    }
    let an = analyse(&g, &gains, 5, &LobeParams::default()).unwrap();
    assert!(
        an.strong_sidelobes,
        "{} vs {}",
        an.mean_sidelobe_sensitivity, an.mean_mainlobe_sensitivity
    );
    let (v, mean) = an.mainlobe_overlaps(&w).unwrap();
    assert_eq!(v.len(), 4);
    assert!((mean - v.iter().sum::<f64>() / 4.0).abs() < 1e-15);
    // Concentric caps: overlap = area ratio of the smaller to the larger.
    for (f, o) in v.iter().enumerate() {
        let want = cap_area(11.0 - f as f64) / cap_area(12.0 - f as f64);
        assert!((o - want).abs() < 0.05, "pair {f}: {o} vs {want}");
    }
    let (sv, _) = an.sidelobe_overlaps(&w).unwrap();
    assert!(sv.iter().all(|&o| o > 0.3 && o < 0.9), "{sv:?}");
    // Without the sidelobe: not strong.
    let weak: Vec<f64> = (0..5)
        .flat_map(|_| {
            vmf_map(
                &g,
                &[(Direction::from_degrees(0.0, 0.0), kappa_for(12.0, 3.0), 1.0)],
            )
        })
        .collect();
    let an = analyse(&g, &weak, 5, &LobeParams::default()).unwrap();
    assert!(!an.strong_sidelobes);
}

#[test]
fn bad_input_is_a_clear_error() {
    let g = AzElGrid::with_step_degrees(10.0).unwrap();
    let w = g.solid_angles();
    let good = vmf_map(&g, &[(Direction::from_degrees(0.0, 0.0), 20.0, 1.0)]);
    let p = LobeParams::default();
    let mut nan = good.clone();
    nan[17] = f64::NAN;
    match find_lobes(&g, &w, &nan, &p, 3) {
        Err(LobesError::InvalidGain {
            frequency: 3,
            direction: 17,
            value,
        }) => assert!(value.is_nan()),
        other => panic!("{other:?}"),
    }
    let mut neg = good.clone();
    neg[5] = -1.0;
    let e = find_lobes(&g, &w, &neg, &p, 0).unwrap_err();
    assert!(e.to_string().contains("direction index 5 is -1"), "{e}");
    let e = find_lobes(&g, &w, &good[..100], &p, 0).unwrap_err();
    assert!(
        matches!(
            e,
            LobesError::GridMismatch {
                expected: 648,
                got: 100,
                ..
            }
        ),
        "{e}"
    );
    let e = analyse(&g, &good[..600], 1, &p).unwrap_err();
    assert!(e.to_string().contains("648"), "{e}");
    let e = find_lobes(&g, &w, &vec![0.0; g.len()], &p, 0).unwrap_err();
    assert!(matches!(e, LobesError::ZeroPattern { frequency: 0 }));
    let empty = Region::default();
    assert!(matches!(
        overlap(&empty, &empty, &w),
        Err(LobesError::EmptyRegion { .. })
    ));
    assert!(matches!(
        total_sensitivity(&empty, &good, 1.0, &w, Directivity::Power),
        Err(LobesError::EmptyRegion { .. })
    ));
    // One frequency: overlaps are undefined.
    let an = analyse(&g, &good, 1, &p).unwrap();
    let e = an.mainlobe_overlaps(&w).unwrap_err();
    assert!(
        matches!(
            e,
            LobesError::TooFewFrequencies {
                needed: 2,
                got: 1,
                ..
            }
        ),
        "{e}"
    );
    assert!(adjacent_overlaps(&[], &w, "x").is_err());
    let bad = LobeParams {
        mainlobe_drop_db: -3.0,
        ..p
    };
    assert!(find_lobes(&g, &w, &good, &bad, 0).is_err());
}

/// Eq. 6.1 with D the power: a vMF amplitude lobe exp(κ(μ·x̂ − 1)) has power
/// exp(2κ(μ·x̂ − 1)), so over the −3 dB cap (amplitude ≥ t = 10^(−3/20)) the power
/// integrates to 2π(1 − t²)/(2κ), against 2π(1 − t)/κ for the amplitude; the regions
/// are the same cells.
#[test]
fn power_directivity_of_a_vmf_mainlobe() {
    let g = AzElGrid::with_step_degrees(0.5).unwrap();
    let w = g.solid_angles();
    let k = kappa_for(15.0, 3.0);
    let gains = vmf_map(&g, &[(Direction::from_degrees(30.0, 10.0), k, 1.0)]);
    let amp = find_lobes(&g, &w, &gains, &LobeParams::default(), 0).unwrap();
    let pow_params = LobeParams {
        directivity: Directivity::Power,
        ..LobeParams::default()
    };
    let pow = find_lobes(&g, &w, &gains, &pow_params, 0).unwrap();
    assert_eq!(amp.mainlobe, pow.mainlobe);
    assert_eq!(amp.sidelobes, pow.sidelobes);
    let t = db_to_lin(-3.0);
    let want_amp = 2.0 * PI * (1.0 - t) / k;
    let want_pow = 2.0 * PI * (1.0 - t * t) / (2.0 * k);
    let (e_a, e_p) = (
        amp.mainlobe_sensitivity / want_amp - 1.0,
        pow.mainlobe_sensitivity / want_pow - 1.0,
    );
    eprintln!("T_ML relative error: amplitude {e_a:+.2e}, power {e_p:+.2e}");
    assert!(e_a.abs() < 0.01 && e_p.abs() < 0.01, "{e_a} {e_p}");
    // The two differ by far more than the discretisation error.
    assert!(want_amp / want_pow > 1.1);
    // total_sensitivity agrees with find_lobes in both.
    let tp = total_sensitivity(&pow.mainlobe, &gains, pow.peak_gain, &w, Directivity::Power);
    assert!((tp.unwrap() - pow.mainlobe_sensitivity).abs() < 1e-12);
}

/// A pattern that is constant in each 10° elevation row, so every T is a hand sum of
/// row gains × exact row-band solid angles 2π(sin ϑ_top − sin ϑ_bottom):
/// rows centred at 85°, 75°, 65° have amplitude 1, 0.9, 0.8 (all above −3 dB: the
/// mainlobe is the cap above 60°), rows at 55° and 45° have 0.5 (−6 dB: the sidelobe
/// region, 40°–60°), every other row 0.1 (−20 dB, below the floor).
/// T_ML = 2π[(1 − sin 80°)·D(1) + (sin 80° − sin 70°)·D(0.9) + (sin 70° − sin 60°)·D(0.8)],
/// T_SL = 2π(sin 60° − sin 40°)·D(0.5), with D(a) = a or a².
/// T_SL / T_ML is 0.973 in amplitude and 0.564 in power, so strong_ratio 0.9 calls the
/// sidelobes strong in amplitude and not in power: the ratio means different things.
#[test]
fn row_pattern_sensitivities_by_hand_in_amplitude_and_power() {
    let g = AzElGrid::with_step_degrees(10.0).unwrap();
    let w = g.solid_angles();
    let row_gain = |el: f64| match el.round() as i64 {
        85 => 1.0,
        75 => 0.9,
        65 => 0.8,
        55 | 45 => 0.5,
        _ => 0.1,
    };
    let gains: Vec<f64> = (0..g.len())
        .map(|i| row_gain(g.centre(i).el.to_degrees()))
        .collect();
    let s = |deg: f64| deg.to_radians().sin();
    let band = |lo: f64, hi: f64| 2.0 * PI * (s(hi) - s(lo));
    for (dir, d) in [
        (Directivity::Amplitude, (|a: f64| a) as fn(f64) -> f64),
        (Directivity::Power, |a: f64| a * a),
    ] {
        let want_ml =
            band(80.0, 90.0) * d(1.0) + band(70.0, 80.0) * d(0.9) + band(60.0, 70.0) * d(0.8);
        let want_sl = band(40.0, 60.0) * d(0.5);
        let p = LobeParams {
            directivity: dir,
            strong_ratio: 0.9,
            ..LobeParams::default()
        };
        // Two identical frequencies: the means equal the single values.
        let two: Vec<f64> = gains.iter().chain(gains.iter()).copied().collect();
        let an = analyse(&g, &two, 2, &p).unwrap();
        let l = &an.per_frequency[0];
        assert!((l.mainlobe_solid_angle - band(60.0, 90.0)).abs() < 1e-12);
        assert!((l.sidelobe_solid_angle - band(40.0, 60.0)).abs() < 1e-12);
        assert!(
            (an.mean_mainlobe_sensitivity - want_ml).abs() < 1e-12,
            "{dir}: T_ML {} vs {want_ml}",
            an.mean_mainlobe_sensitivity
        );
        assert!(
            (an.mean_sidelobe_sensitivity - want_sl).abs() < 1e-12,
            "{dir}: T_SL {} vs {want_sl}",
            an.mean_sidelobe_sensitivity
        );
        let ratio = want_sl / want_ml;
        match dir {
            Directivity::Amplitude => {
                assert!((ratio - 0.973).abs() < 1e-3, "{ratio}");
                assert!(an.strong_sidelobes);
            }
            Directivity::Power => {
                assert!((ratio - 0.564).abs() < 1e-3, "{ratio}");
                assert!(!an.strong_sidelobes);
            }
        }
        let cap: Vec<usize> = l.mainlobe.cells().to_vec();
        let t = total_sensitivity(&Region::from_cells(cap), &gains, 1.0, &w, dir).unwrap();
        assert!((t - want_ml).abs() < 1e-12);
    }
}

#[test]
fn directivity_parses_and_names_the_choices() {
    assert_eq!(
        "amplitude".parse::<Directivity>(),
        Ok(Directivity::Amplitude)
    );
    assert_eq!("power".parse::<Directivity>(), Ok(Directivity::Power));
    assert_eq!(Directivity::default(), Directivity::Amplitude);
    assert_eq!(LobeParams::default().directivity, Directivity::Amplitude);
    let e = "intensity".parse::<Directivity>().unwrap_err().to_string();
    assert!(
        e.contains("directivity") && e.contains("intensity") && e.contains("\"power\""),
        "{e}"
    );
    assert_eq!(
        serde_json::to_string(&Directivity::Power).unwrap(),
        "\"power\""
    );
}
