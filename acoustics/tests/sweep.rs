//! The per-frequency sweep of a hex-mesh shape (`beampattern::sweep_hex_mesh`): each
//! frequency on its own grid of λ_f/ppw, the same values as solving that frequency
//! alone, and an oversized sweep refused before anything is solved.

use acoustics::beampattern::{sweep_hex_mesh, Boundary, GridReport, HexShape, Scene, SweepGrids};
use acoustics::error::AcousticsError;
use acoustics::helmholtz::SolverParams;
use acoustics::source::Excitation;

/// A 3 × 3 × 3 block of 1 mm hex elements (VTK vertex order), nodes in metres.
fn block() -> (Vec<[f64; 3]>, Vec<[usize; 8]>) {
    let n = 4;
    let id = |i: usize, j: usize, k: usize| i + n * (j + n * k);
    let mut nodes = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                nodes.push([i as f64 * 1e-3, j as f64 * 1e-3, k as f64 * 1e-3]);
            }
        }
    }
    let mut elements = Vec::new();
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                elements.push([
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    (nodes, elements)
}

/// The block with a monopole 3 mm above its top face and the staircase boundary.
fn monopole_above<'a>(nodes: &'a [[f64; 3]], elements: &'a [[usize; 8]]) -> HexShape<'a> {
    HexShape {
        nodes,
        elements,
        source_m: [1.5e-3, 1.5e-3, 6e-3],
        excitation: Excitation::Monopole,
        boundary: Boundary::Staircase,
    }
}

#[test]
fn each_frequency_is_solved_on_its_own_grid_and_equals_solving_it_alone() {
    let (nodes, elements) = block();
    let shape = monopole_above(&nodes, &elements);
    let freqs = [40e3, 80e3];
    let grids = SweepGrids {
        ppw: 6.0,
        max_spacing_m: None,
        margin_m: 10e-3,
        memory_limit_bytes: 1 << 30,
    };
    let dirs = [[0.0, 0.0], [1.0, 0.5], [-2.0, -1.2]];
    let params = SolverParams::default();
    let mut seen = Vec::new();
    let (bp, infos, reports) = sweep_hex_mesh(
        shape,
        &freqs,
        grids,
        &dirs,
        &params,
        &mut |r: &GridReport| seen.push(r.h_m),
        &mut |_, _, _| {},
        None,
    )
    .unwrap();
    assert_eq!(infos.len(), 2);
    assert_eq!(seen.len(), 2);
    for (fi, &f) in freqs.iter().enumerate() {
        let h = 343.0 / f / 6.0;
        assert!(
            (reports[fi].h_m - h).abs() < 1e-15,
            "{} vs {h}",
            reports[fi].h_m
        );
        let scene = Scene::from_hex_mesh(
            &nodes,
            &elements,
            shape.source_m,
            &[f],
            grids.ppw,
            grids.margin_m,
            grids.memory_limit_bytes,
        )
        .unwrap();
        let (alone, _) = scene
            .beampattern(&[f], &dirs, &params, &mut |_, _, _| {})
            .unwrap();
        assert_eq!(bp.at_frequency(fi), &alone.values[..], "{f} Hz");
        assert!(bp.at_frequency(fi).iter().all(|v| v.norm() > 0.0));
    }
    // The lower frequency's grid is coarser and has fewer unknowns.
    assert!(reports[0].h_m > reports[1].h_m);
    assert!(infos[0].unknowns < infos[1].unknowns);
}

#[test]
fn an_oversized_sweep_is_refused_before_any_solve() {
    let (nodes, elements) = block();
    let shape = monopole_above(&nodes, &elements);
    let est = |f: f64| Scene::estimate_hex_shape(&shape, &[f], 6.0, 10e-3).unwrap();
    let (small, large) = (est(40e3), est(80e3));
    assert!(small < large);
    let grids = SweepGrids {
        ppw: 6.0,
        max_spacing_m: None,
        margin_m: 10e-3,
        memory_limit_bytes: large - 1,
    };
    let mut grids_built = 0;
    let err = sweep_hex_mesh(
        shape,
        &[40e3, 80e3],
        grids,
        &[[0.0, 0.0]],
        &SolverParams::default(),
        &mut |_| grids_built += 1,
        &mut |_, _, _| {},
        None,
    )
    .unwrap_err();
    assert!(
        matches!(err, AcousticsError::TooLarge { estimate_bytes, .. } if estimate_bytes == large),
        "{err:?}"
    );
    assert_eq!(
        grids_built, 0,
        "the 40 kHz grid was built before the refusal"
    );
}

/// A rigid patch is checked with its scene: bad numbers before any grid, a ball that
/// selects no boundary face (or only faces parallel to its velocity) by name; a patch
/// on the block's top face applies its volume flux, V_z times the selected area.
#[test]
fn a_rigid_patch_is_checked_and_carries_its_flux() {
    let (nodes, elements) = block();
    let scene = |centre: [f64; 3], radius_m: f64, velocity: [f64; 3]| {
        let shape = HexShape {
            nodes: &nodes,
            elements: &elements,
            source_m: centre,
            excitation: Excitation::RigidPatch { radius_m, velocity },
            boundary: Boundary::Staircase,
        };
        Scene::from_hex_shape(shape, &[40e3], 6.0, 10e-3, 1 << 30)
    };
    for (r, v) in [
        (0.0, [0.0, 0.0, 1.0]),
        (f64::NAN, [0.0, 0.0, 1.0]),
        (1e-3, [0.0; 3]),
    ] {
        let err = scene([1.5e-3, 1.5e-3, 3e-3], r, v).unwrap_err();
        assert!(
            matches!(err, AcousticsError::InvalidParameter { .. }),
            "{err}"
        );
    }
    let err = scene([1.5e-3, 1.5e-3, 8e-3], 5e-4, [0.0, 0.0, 1.0]).unwrap_err();
    assert!(matches!(err, AcousticsError::EmptyPatch { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("radius 5.000e-4 m around (1.500000e-3, 1.500000e-3, 8.000000e-3) m"),
        "{msg}"
    );
    // The top face's faces all have normal +z: a velocity along x moves none of them.
    let err = scene([1.5e-3, 1.5e-3, 3e-3], 1.5e-3, [1.0, 0.0, 0.0]).unwrap_err();
    assert!(matches!(err, AcousticsError::EmptyPatch { .. }), "{err:?}");
    let s = scene([1.5e-3, 1.5e-3, 3e-3], 2.5e-3, [0.0, 0.0, 2.0]).unwrap();
    let p = s.patch.expect("a patch reports its flux");
    assert!(p.faces > 0);
    assert!(p.flux > 0.0 && p.flux <= 2.0 * p.faces as f64 * s.grid.h * s.grid.h * (1.0 + 1e-12));
    assert_eq!(s.excitation.kind(), "patch");
    // The monopole path is unchanged: its scene has no patch.
    let m = Scene::from_hex_mesh(
        &nodes,
        &elements,
        [1.5e-3, 1.5e-3, 6e-3],
        &[40e3],
        6.0,
        10e-3,
        1 << 30,
    )
    .unwrap();
    assert!(m.patch.is_none() && m.excitation == Excitation::Monopole);
}

/// With a spacing cap, a frequency whose λ/ppw would exceed it is solved on a grid of the
/// cap's spacing; a frequency already finer keeps λ/ppw.
#[test]
fn a_spacing_cap_refines_only_the_frequencies_it_binds() {
    let (nodes, elements) = block();
    let shape = monopole_above(&nodes, &elements);
    // λ/6 is 1.43 mm at 40 kHz and 0.71 mm at 80 kHz; the cap of 1 mm binds at 40 kHz only.
    let cap = 1e-3;
    let grids = SweepGrids {
        ppw: 6.0,
        max_spacing_m: Some(cap),
        margin_m: 10e-3,
        memory_limit_bytes: 1 << 30,
    };
    let (_, _, reports) = sweep_hex_mesh(
        shape,
        &[40e3, 80e3],
        grids,
        &[[0.0, 0.0]],
        &SolverParams::default(),
        &mut |_| {},
        &mut |_, _, _| {},
        None,
    )
    .unwrap();
    assert!((reports[0].h_m - cap).abs() < 1e-15, "{}", reports[0].h_m);
    assert!(
        (reports[1].h_m - 343.0 / 80e3 / 6.0).abs() < 1e-15,
        "{}",
        reports[1].h_m
    );
    assert_eq!(
        acoustics::grid::nodes_per_wavelength_at(40e3, 6.0, Some(cap)),
        343.0 / 40e3 / cap
    );
    assert_eq!(
        acoustics::grid::nodes_per_wavelength_at(80e3, 6.0, Some(cap)),
        6.0
    );
    assert_eq!(
        acoustics::grid::nodes_per_wavelength_at(40e3, 6.0, None),
        6.0
    );
}
