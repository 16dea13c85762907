//! Which shapes enter the KS test (thesis 6.1: only those with strong sidelobes), on
//! constructed shapes and on real analyses whose strong sidelobes are known by
//! construction.

use lobes::grid::{AzElGrid, Direction, SphericalGrid};
use lobes::lobe::{analyse, db_to_lin, LobeParams};
use lobes::sample::{select, Exclusion, KsOutcome, KsSelection, ShapeOverlaps, KS_MIN_SHAPES};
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

/// Every shape is either in both samples or excluded for a stated reason, and `select`
/// agrees with `excludes`.
#[test]
fn excludes_names_why_a_shape_is_left_out() {
    let mut v = five();
    v[2].sidelobe = Some(f64::NAN);
    use Exclusion::{NoSidelobe, NotStrong};
    for (selection, want) in [
        (
            KsSelection::StrongSidelobes,
            [
                None,
                Some(NotStrong),
                Some(NoSidelobe),
                Some(NotStrong),
                None,
            ],
        ),
        (
            KsSelection::WithSidelobe,
            [None, None, Some(NoSidelobe), Some(NoSidelobe), None],
        ),
    ] {
        let got: Vec<_> = v.iter().map(|s| selection.excludes(s)).collect();
        assert_eq!(got, want, "{selection}");
        let taken: Vec<usize> = (0..v.len()).filter(|&i| want[i].is_none()).collect();
        assert_eq!(select(&v, selection).shapes, taken, "{selection}");
    }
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

/// Each group against the rest, by hand: group 0 = shapes 0, 1 (mainlobe 0.9, 0.95;
/// sidelobe 0.1, 0.6), group 1 = shapes 2–4 (mainlobe 0.5, 0.6, 0.7; sidelobe 0.2, 0.3,
/// 0.4). Mainlobe: every value of group 0 above every other, D = 1, and the exact
/// p-value for sizes 2 and 3 is the share of the C(5, 2) = 10 orderings as extreme,
/// 2 / 10 = 0.2. Sidelobe: D = 1/2 (at 0.1, and at 0.4: 1/2 − 1); of the 10 orderings
/// only y x y x y has D < 1/2 (1/3), so p = 9/10 (scipy 1.17.1 `ks_2samp(...,
/// method="exact")` gives 0.2 and 0.9 too). Two groups tested: Bonferroni × 2.
#[test]
fn each_group_against_the_rest_by_hand() {
    use lobes::sample::against_rest;
    let s = |m, sl| shape(m, Some(sl), true);
    let shapes = vec![
        s(0.9, 0.1),
        s(0.95, 0.6),
        s(0.5, 0.2),
        s(0.6, 0.3),
        s(0.7, 0.4),
    ];
    let samples = select(&shapes, KsSelection::StrongSidelobes);
    let c = against_rest(&samples, &[0, 0, 1, 1, 1], 2).unwrap();
    assert_eq!(c.len(), 2);
    for (g, (n, m)) in [(2, 3), (3, 2)].into_iter().enumerate() {
        assert_eq!((c[g].group, c[g].shapes, c[g].rest_shapes), (g, n, m));
        let (KsOutcome::Tested(ml), KsOutcome::Tested(sl)) = (&c[g].mainlobe, &c[g].sidelobe)
        else {
            panic!("{:?}", c[g]);
        };
        assert_eq!(ml.statistic, 1.0);
        assert!((ml.pvalue - 0.2).abs() < 1e-12, "{}", ml.pvalue);
        assert!((sl.statistic - 0.5).abs() < 1e-15, "{}", sl.statistic);
        assert!((sl.pvalue - 0.9).abs() < 1e-12, "{}", sl.pvalue);
        assert!((c[g].mainlobe_pvalue_bonferroni.unwrap() - 0.4).abs() < 1e-12);
        assert_eq!(c[g].sidelobe_pvalue_bonferroni, Some(1.0));
    }
    // A third group of one shape is not tested (and not counted by Bonferroni); the
    // others now have it in their rest.
    let mut more = shapes.clone();
    more.push(s(0.8, 0.5));
    let samples = select(&more, KsSelection::StrongSidelobes);
    let c = against_rest(&samples, &[0, 0, 1, 1, 1, 2], 3).unwrap();
    assert_eq!((c[0].rest_shapes, c[1].rest_shapes), (4, 3));
    match &c[2].mainlobe {
        KsOutcome::NotTested { reason } => assert!(
            reason.starts_with("1 of the group's shapes and 5 of the others'")
                && reason.contains("at least 2 on each side"),
            "{reason}"
        ),
        other => panic!("{other:?}"),
    }
    assert_eq!(c[2].mainlobe_pvalue_bonferroni, None);
    let KsOutcome::Tested(k) = &c[0].mainlobe else {
        panic!("{:?}", c[0])
    };
    // group 0 (0.9, 0.95) against 0.5, 0.6, 0.7, 0.8: D = 1, p = 2 / C(6, 2) = 2/15
    assert_eq!(k.statistic, 1.0);
    assert!((k.pvalue - 2.0 / 15.0).abs() < 1e-12, "{}", k.pvalue);
    assert!((c[0].mainlobe_pvalue_bonferroni.unwrap() - 4.0 / 15.0).abs() < 1e-12);
    // Shapes outside the sample (weak sidelobes) do not enter, and a missing label fails.
    assert!(against_rest(&samples, &[0, 0, 1], 2).is_err());
}

#[test]
fn ecdf_steps_and_bonferroni() {
    use lobes::stats::{bonferroni, ecdf};
    assert_eq!(
        ecdf(&[0.3, 0.1, 0.3, 0.2]).unwrap(),
        vec![(0.1, 0.25), (0.2, 0.5), (0.3, 1.0)]
    );
    assert!(ecdf(&[]).unwrap().is_empty());
    assert!(ecdf(&[0.1, f64::NAN]).is_err());
    assert!((bonferroni(0.2, 3) - 0.6).abs() < 1e-15);
    assert_eq!(bonferroni(0.5, 3), 1.0);
    assert_eq!(bonferroni(0.5, 0), 0.5);
}
