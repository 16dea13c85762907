//! Grids: solid angles sum to 4π, HEALPix centres / ang2pix / neighbours against healpy
//! 1.20.1 (values computed with healpy on this project's machine), adjacency properties,
//! resampling accuracy against an analytic field.

// The healpy tables are kept verbatim; some entries equal π/4, π/2, π.
#![allow(clippy::approx_constant)]

use lobes::grid::{AzElGrid, Direction, Grid, SphericalGrid};
use lobes::healpix::HealpixGrid;
use lobes::resample;
use std::f64::consts::PI;

#[test]
fn solid_angles_sum_to_4pi() {
    let grids: Vec<Box<dyn SphericalGrid>> = vec![
        Box::new(AzElGrid::with_step_degrees(1.0).unwrap()),
        Box::new(AzElGrid::with_step_degrees(0.5).unwrap()),
        Box::new(AzElGrid::new(7, 5).unwrap()),
        Box::new(HealpixGrid::new(1).unwrap()),
        Box::new(HealpixGrid::new(64).unwrap()),
    ];
    for g in &grids {
        let s: f64 = g.solid_angles().iter().sum();
        let e = (s - 4.0 * PI).abs() / (4.0 * PI);
        eprintln!("{}: sum ΔΩ − 4π relative {e:e}", g.describe());
        assert!(e <= 1e-12, "{}: {s}", g.describe());
    }
}

#[test]
fn azel_cell_solid_angle_is_exact() {
    // Δφ (sin ϑ_top − sin ϑ_bottom) for the 1° cell at 44°..45° elevation.
    let g = AzElGrid::with_step_degrees(1.0).unwrap();
    let i = g.index(90 + 44, 10);
    let want = 1f64.to_radians() * (45f64.to_radians().sin() - 44f64.to_radians().sin());
    assert!((g.solid_angle(i) - want).abs() < 1e-17);
    let c = g.centre(i);
    assert!((c.el.to_degrees() - 44.5).abs() < 1e-12 && (c.az.to_degrees() + 169.5).abs() < 1e-12);
}

#[test]
fn azel_adjacency_wraps_and_closes_over_poles() {
    let g = AzElGrid::new(36, 18).unwrap();
    let mut nb = Vec::new();
    // Column 0 and column 35 are neighbours (azimuth ±180°).
    g.neighbours(g.index(9, 0), &mut nb);
    assert!(nb.contains(&g.index(9, 35)) && nb.contains(&g.index(8, 35)) && nb.len() == 8);
    // The top row: all 35 other cells of the row plus 3 below.
    g.neighbours(g.index(17, 4), &mut nb);
    assert_eq!(nb.len(), 35 + 3);
    assert!(nb.contains(&g.index(17, 22)));
    // Symmetry.
    for i in 0..g.len() {
        g.neighbours(i, &mut nb);
        let mut back = Vec::new();
        for &j in &nb.clone() {
            g.neighbours(j, &mut back);
            assert!(back.contains(&i), "{i} -> {j} not symmetric");
        }
    }
}

/// (nside, nested pixel, az (healpy phi), el (π/2 − theta), sorted neighbours), healpy 1.20.1.
const HEALPY: &[(usize, usize, f64, f64, &[usize])] = &[
    (
        1,
        0,
        0.7853981633974483,
        0.7297276562269662,
        &[1, 2, 3, 4, 5, 8],
    ),
    (1, 4, 0.0, 0.0, &[0, 3, 5, 7, 8, 11]),
    (1, 6, 3.141592653589793, 0.0, &[1, 2, 5, 7, 9, 10]),
    (
        1,
        10,
        3.926990816987241,
        -0.7297276562269666,
        &[2, 6, 7, 8, 9, 11],
    ),
    (
        2,
        0,
        0.7853981633974483,
        0.3398369094541218,
        &[1, 2, 3, 17, 19, 22, 23, 35],
    ),
    (
        2,
        10,
        3.534291735288517,
        0.7297276562269662,
        &[5, 7, 8, 9, 11, 25, 27],
    ),
    (
        2,
        16,
        0.0,
        -0.33983690945412204,
        &[17, 18, 19, 34, 35, 45, 47],
    ),
    (
        2,
        27,
        3.141592653589793,
        0.3398369094541218,
        &[4, 5, 8, 10, 24, 25, 26],
    ),
    (
        2,
        40,
        3.9269908169872414,
        -1.1596584644725487,
        &[32, 36, 37, 41, 42, 43, 44, 46],
    ),
    (
        2,
        47,
        5.497787143782138,
        -0.33983690945412204,
        &[12, 16, 18, 28, 29, 44, 45, 46],
    ),
    (
        4,
        10,
        0.19634954084936207,
        0.7297276562269662,
        &[8, 9, 11, 53, 55, 77, 79],
    ),
    (
        4,
        54,
        5.694136684631499,
        0.7297276562269662,
        &[49, 51, 52, 53, 55, 57, 60, 61],
    ),
    (
        4,
        167,
        4.319689898685965,
        -0.5235987755982991,
        &[112, 114, 120, 164, 165, 166, 172, 173],
    ),
    (
        4,
        191,
        5.497787143782138,
        -0.1674480792196893,
        &[48, 72, 74, 116, 117, 188, 189, 190],
    ),
    (
        16,
        1535,
        1.5707963267948966,
        0.6751315329370315,
        &[84, 85, 424, 426, 1532, 1533, 1534],
    ),
    (
        16,
        2522,
        2.405281875404685,
        -0.33983690945412204,
        &[2509, 2511, 2520, 2521, 2523, 2533, 2544, 2545],
    ),
    (
        16,
        3071,
        5.497787143782138,
        -0.041678732422578024,
        &[768, 1192, 1194, 1876, 1877, 3068, 3069, 3070],
    ),
    (
        128,
        23412,
        2.658824975171178,
        0.8606713963627615,
        &[23387, 23390, 23391, 23409, 23411, 23413, 23414, 23415],
    ),
    (
        128,
        65536,
        0.0,
        -0.7227615888992984,
        &[65537, 65538, 65539, 141994, 141995, 185685, 185687],
    ),
    (
        128,
        91999,
        1.4480778637640452,
        0.09912056165124072,
        &[91996, 91997, 91998, 92020, 92021, 94728, 94730, 94752],
    ),
    (
        128,
        156710,
        2.0918778005874343,
        -0.8945825920232342,
        &[
            156705, 156707, 156708, 156709, 156711, 156713, 156716, 156717,
        ],
    ),
    (
        128,
        196607,
        5.497787143782138,
        -0.005208356881134746,
        &[49152, 76456, 76458, 120148, 120149, 196604, 196605, 196606],
    ),
];

/// (nside, az, el, nested pixel from healpy.ang2pix).
const ANG2PIX: &[(usize, f64, f64, usize)] = &[
    (4, -1.2375837617997092, -0.4591081385149719, 187),
    (4, -1.5401998051944779, -0.11006950776087318, 115),
    (4, 0.028577553857860316, 0.10719990654371658, 76),
    (4, 3.1133201005782967, 0.6252794064529189, 111),
    (4, 0.7676747392672367, 1.360266335148907, 15),
    (4, -1.7887682043279145, -0.7471844198979735, 165),
    (64, 0.707107188044112, -1.148416567752454, 33372),
    (64, -2.917406850243462, 0.029782042977687856, 26308),
    (64, -0.21233380514734268, 0.9869263406048869, 14273),
    (64, 0.811952503519767, 0.028239046224449935, 4),
    (64, -0.019644784797481663, -0.5293473886978711, 16532),
    (64, -3.0674886055886197, -0.6626341900263809, 43707),
];

#[test]
fn healpix_matches_healpy() {
    let mut cache: std::collections::HashMap<usize, HealpixGrid> = Default::default();
    let mut nb = Vec::new();
    for &(nside, p, az, el, want_nb) in HEALPY {
        let g = cache
            .entry(nside)
            .or_insert_with(|| HealpixGrid::new(nside).unwrap());
        let c = g.centre(p);
        let d = c.angle_to(Direction::new(az, el));
        assert!(
            d < 1e-12,
            "nside {nside} pixel {p}: centre off by {d:e} rad"
        );
        g.neighbours(p, &mut nb);
        assert_eq!(nb.as_slice(), want_nb, "nside {nside} pixel {p} neighbours");
    }
    for &(nside, az, el, want) in ANG2PIX {
        let g = cache
            .entry(nside)
            .or_insert_with(|| HealpixGrid::new(nside).unwrap());
        assert_eq!(
            g.locate(Direction::new(az, el)),
            want,
            "ang2pix nside {nside} ({az}, {el})"
        );
    }
}

#[test]
fn healpix_structure() {
    for nside in [2usize, 8, 32] {
        let g = HealpixGrid::new(nside).unwrap();
        let mut nb = Vec::new();
        let mut back = Vec::new();
        let mut sevens = 0;
        for p in 0..g.len() {
            assert_eq!(
                g.locate(g.centre(p)),
                p,
                "nside {nside}: centre of {p} located elsewhere"
            );
            g.neighbours(p, &mut nb);
            assert!(
                nb.len() == 7 || nb.len() == 8,
                "nside {nside} pixel {p}: {} neighbours",
                nb.len()
            );
            sevens += usize::from(nb.len() == 7);
            for &j in &nb {
                g.neighbours(j, &mut back);
                assert!(back.contains(&p));
            }
        }
        // 8 points where three faces meet, three pixels at each.
        assert_eq!(sevens, 24, "nside {nside}");
    }
    assert!(HealpixGrid::new(3).is_err());
}

#[test]
fn grid_is_recognised_from_directions() {
    let g = AzElGrid::with_step_degrees(5.0).unwrap();
    // Reverse order: the permutation must map back.
    let dirs: Vec<[f64; 2]> = (0..g.len())
        .rev()
        .map(|i| [g.centre(i).az, g.centre(i).el])
        .collect();
    let (found, perm) = Grid::from_directions(&dirs, 1e-9).unwrap();
    assert_eq!(found.as_dyn().describe(), "azel 72x36");
    assert_eq!(perm[0], g.len() - 1);
    let h = HealpixGrid::new(4).unwrap();
    let dirs: Vec<[f64; 2]> = (0..h.len())
        .map(|i| [h.centre(i).az, h.centre(i).el])
        .collect();
    let (found, perm) = Grid::from_directions(&dirs, 1e-9).unwrap();
    assert_eq!(found.as_dyn().describe(), "healpix nside 4");
    assert!(perm.iter().enumerate().all(|(i, &p)| i == p));
    let e = Grid::from_directions(&dirs[..100], 1e-9).unwrap_err();
    assert!(e.to_string().contains("100 directions"), "{e}");
}

fn vmf(mu: [f64; 3], kappa: f64, d: Direction) -> f64 {
    let u = d.to_unit();
    (kappa * (mu[0] * u[0] + mu[1] * u[1] + mu[2] * u[2] - 1.0)).exp()
}

#[test]
fn resampling_converges_for_a_smooth_field() {
    let mu = Direction::from_degrees(40.0, 25.0).to_unit();
    let mu2 = Direction::from_degrees(-170.0, 80.0).to_unit();
    let f = |d: Direction| vmf(mu, 8.0, d) + 0.5 * vmf(mu2, 4.0, d);
    let target = HealpixGrid::new(32).unwrap();
    let mut errs = Vec::new();
    for step in [4.0, 2.0, 1.0] {
        let src = AzElGrid::with_step_degrees(step).unwrap();
        let v: Vec<f64> = src.centres().into_iter().map(f).collect();
        let r = resample(&src, &v, &target).unwrap();
        let e = (0..target.len())
            .map(|i| (r[i] - f(target.centre(i))).abs())
            .fold(0.0, f64::max);
        errs.push(e);
    }
    eprintln!("azel → healpix 32, max error at 4°, 2°, 1°: {errs:?}");
    assert!(
        errs[1] < errs[0] / 3.0 && errs[2] < errs[1] / 3.0,
        "{errs:?}"
    );
    assert!(errs[2] < 2e-3);
    let mut errs = Vec::new();
    let target = AzElGrid::with_step_degrees(3.0).unwrap();
    for nside in [16, 32, 64] {
        let src = HealpixGrid::new(nside).unwrap();
        let v: Vec<f64> = src.centres().into_iter().map(f).collect();
        let r = resample(&src, &v, &target).unwrap();
        let e = (0..target.len())
            .map(|i| (r[i] - f(target.centre(i))).abs())
            .fold(0.0, f64::max);
        errs.push(e);
    }
    eprintln!("healpix 16/32/64 → azel 3°, max error: {errs:?}");
    assert!(
        errs[1] < errs[0] / 2.5 && errs[2] < errs[1] / 2.5,
        "{errs:?}"
    );
    assert!(resample(&src_small(), &[1.0; 3], &target).is_err());
}

fn src_small() -> AzElGrid {
    AzElGrid::new(4, 2).unwrap()
}
