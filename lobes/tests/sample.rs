//! Which shapes enter the KS test (thesis 6.1: only those with strong sidelobes), on
//! constructed shapes and on real analyses whose strong sidelobes are known by
//! construction.

use lobes::grid::{AzElGrid, Direction, SphericalGrid};
use lobes::lobe::{analyse, db_to_lin, LobeParams};
use lobes::sample::{select, KsOutcome, KsSelection, ShapeOverlaps, KS_MIN_SHAPES};
use lobes::KsMethod;

fn shape(mainlobe: f64, sidelobe: Option<f64>, strong: bool) -> ShapeOverlaps {
    ShapeOverlaps {
        mainlobe,
        sidelobe,
        strong_sidelobes: strong,
    }
}

/// Five shapes: 0, 2, 4 strong; 1 weak with a sidelobe; 3 weak without one.
fn five() -> Vec<ShapeOverlaps> {
    vec![
        shape(0.90, Some(0.20), true),
        shape(0.70, Some(0.75), false),
        shape(0.80, Some(0.30), true),
        shape(0.60, None, false),
        shape(0.85, Some(0.10), true),
    ]
}

#[test]
fn strong_sidelobe_selection_takes_both_samples_from_the_strong_shapes() {
    let s = select(&five(), KsSelection::StrongSidelobes);
    assert_eq!(s.shapes, vec![0, 2, 4]);
    assert_eq!(s.mainlobe, vec![0.90, 0.80, 0.85]);
    assert_eq!(s.sidelobe, vec![0.20, 0.30, 0.10]);
    assert_eq!(s.candidates, 5);
    assert!(s.undefined_sidelobe.is_empty());
    // Every mainlobe overlap above every sidelobe one: D = 1; n = m = 3, the exact
    // two-sided p-value is 2 / C(6, 3) = 0.1 (both extreme orderings).
    match s.test().unwrap() {
        KsOutcome::Tested(k) => {
            assert_eq!(k.statistic, 1.0);
            assert!((k.pvalue - 0.1).abs() < 1e-12, "{}", k.pvalue);
            assert_eq!(k.method, KsMethod::Exact);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn with_sidelobe_selection_takes_every_shape_with_a_sidelobe_overlap() {
    let s = select(&five(), KsSelection::WithSidelobe);
    assert_eq!(s.shapes, vec![0, 1, 2, 4]);
    assert_eq!(s.mainlobe, vec![0.90, 0.70, 0.80, 0.85]);
    assert_eq!(s.sidelobe, vec![0.20, 0.75, 0.30, 0.10]);
    // Shape 1's sidelobe (0.75) lies above its mainlobe (0.70): sorted mainlobe
    // 0.70 0.80 0.85 0.90, sidelobe 0.10 0.20 0.30 0.75; the largest ECDF gap is at 0.30,
    // 3/4 of the sidelobe sample and none of the mainlobe: D = 3/4.
    match s.test().unwrap() {
        KsOutcome::Tested(k) => assert!((k.statistic - 0.75).abs() < 1e-15, "{}", k.statistic),
        other => panic!("{other:?}"),
    }
}

#[test]
fn too_few_strong_shapes_is_no_test_with_a_reason() {
    let mut one = five();
    for s in one.iter_mut().skip(1) {
        s.strong_sidelobes = false;
    }
    let s = select(&one, KsSelection::StrongSidelobes);
    assert_eq!(s.shapes, vec![0]);
    match s.test().unwrap() {
        KsOutcome::NotTested { reason } => {
            assert!(
                reason.contains("1 of 5 shapes has strong sidelobes")
                    && reason.contains(&format!("at least {KS_MIN_SHAPES}")),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    let none: Vec<ShapeOverlaps> = five()
        .into_iter()
        .map(|s| ShapeOverlaps {
            strong_sidelobes: false,
            ..s
        })
        .collect();
    let s = select(&none, KsSelection::StrongSidelobes);
    assert!(s.shapes.is_empty() && s.mainlobe.is_empty() && s.sidelobe.is_empty());
    match s.test().unwrap() {
        KsOutcome::NotTested { reason } => {
            assert!(reason.starts_with("0 of 5 shapes have"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    // No shapes at all.
    match select(&[], KsSelection::WithSidelobe).test().unwrap() {
        KsOutcome::NotTested { reason } => assert!(reason.starts_with("0 of 0"), "{reason}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn strong_shape_with_undefined_sidelobe_overlap_is_left_out_of_both_samples() {
    let mut v = five();
    v[2].sidelobe = Some(f64::NAN);
    v[4].sidelobe = None;
    let s = select(&v, KsSelection::StrongSidelobes);
    assert_eq!(s.shapes, vec![0]);
    assert_eq!(s.undefined_sidelobe, vec![2, 4]);
    assert_eq!(s.mainlobe.len(), s.sidelobe.len());
}

#[test]
fn selection_parses_and_names_the_choices() {
    assert_eq!(
        "strong_sidelobes".parse::<KsSelection>(),
        Ok(KsSelection::StrongSidelobes)
    );
    assert_eq!(
        "with_sidelobe".parse::<KsSelection>(),
        Ok(KsSelection::WithSidelobe)
    );
    assert_eq!(KsSelection::default(), KsSelection::StrongSidelobes);
    let e = "all".parse::<KsSelection>().unwrap_err().to_string();
    assert!(
        e.contains("\"all\"") && e.contains("strong_sidelobes"),
        "{e}"
    );
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// κ of a von Mises–Fisher lobe whose −3 dB contour lies `alpha_deg` from its centre.
fn kappa(alpha_deg: f64) -> f64 {
    -(db_to_lin(-3.0)).ln() / (1.0 - alpha_deg.to_radians().cos())
}

/// Five frequencies of a mainlobe at (0°, 0°) (−3 dB at 12°) and, with
/// `side = (level dB, −3 dB angle)`, a sidelobe that moves 10° per frequency.
fn pattern(g: &AzElGrid, side: Option<(f64, f64)>) -> Vec<f64> {
    let mut out = Vec::new();
    for f in 0..5 {
        let mut lobes = vec![(Direction::from_degrees(0.0, 0.0), kappa(12.0), 1.0)];
        if let Some((db, alpha)) = side {
            lobes.push((
                Direction::from_degrees(90.0 + 10.0 * f as f64, 0.0),
                kappa(alpha),
                db_to_lin(db),
            ));
        }
        out.extend((0..g.len()).map(|i| {
            let u = g.centre(i).to_unit();
            lobes
                .iter()
                .map(|(d, k, l)| l * (k * (dot(d.to_unit(), u) - 1.0)).exp())
                .fold(0.0, f64::max)
        }));
    }
    out
}

/// Analyses of patterns built to have strong sidelobes or not: the selection takes
/// exactly the strong ones. With T = 2π·level·(1 − c)/κ over the part of a vMF lobe
/// above c × its level: T_ML ≈ 0.116 sr; the mainlobe's own −3..−15 dB ring adds
/// ≈ 0.21 sr to T_SL; a −4 dB sidelobe with its −3 dB contour at 40° adds ≈ 1.9 sr
/// (ratio ≈ 18, strong); a −12 dB one at 15° adds ≈ 0.045 sr (ratio ≈ 2.2, weak).
#[test]
fn selection_on_analyses_of_constructed_patterns() {
    let g = AzElGrid::with_step_degrees(3.0).unwrap();
    let w = g.solid_angles();
    let p = LobeParams::default();
    let kinds = [
        Some((-4.0, 40.0)),
        Some((-12.0, 15.0)),
        None,
        Some((-4.0, 40.0)),
    ];
    let shapes: Vec<ShapeOverlaps> = kinds
        .iter()
        .map(|&k| {
            let an = analyse(&g, &pattern(&g, k), 5, &p).unwrap();
            ShapeOverlaps {
                mainlobe: an.mainlobe_overlaps(&w).unwrap().1,
                sidelobe: an.sidelobe_overlaps(&w).ok().map(|(_, m)| m),
                strong_sidelobes: an.strong_sidelobes,
            }
        })
        .collect();
    let strong: Vec<bool> = shapes.iter().map(|s| s.strong_sidelobes).collect();
    assert_eq!(strong, vec![true, false, false, true]);
    let s = select(&shapes, KsSelection::StrongSidelobes);
    assert_eq!(s.shapes, vec![0, 3]);
    assert_eq!(s.mainlobe, vec![shapes[0].mainlobe, shapes[3].mainlobe]);
    let all = select(&shapes, KsSelection::WithSidelobe);
    assert!(all.shapes.len() > s.shapes.len(), "{:?}", all.shapes);
}
