//! Tests of `deform::fit`: the landmark-space operator against the reference full
//! solve, rigid null-space modes, limits θ → 0 and θ → ∞, degenerate input.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use deform::elasticity::{assemble_stiffness, Material, SymCsc};
use deform::fit::cholesky::SparseCholesky;
use deform::fit::landmark_space::{quadratic_form, Ordering};
use deform::fit::ordering::nested_dissection_dofs;
use deform::fit::{solve_full, FitError, LandmarkSpace, LandmarkSpaceParams, Workspace};
use deform::landmark_selection::{LandmarkSelection, Weights};
use deform::mesh::HexMesh;
use deform::volume::{Volume, LANDMARK, TISSUE};
use deform::DeformError;
use faer::linalg::solvers::Solve;
use faer::{Mat, Par};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        // splitmix64 → uniform in [−1, 1)
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

const LANDMARK_VOXELS: [[usize; 3]; 8] = [
    [1, 1, 0],
    [10, 1, 2],
    [5, 4, 1],
    [2, 5, 2],
    [11, 5, 0],
    [7, 0, 2],
    [0, 3, 1],
    [9, 3, 0],
];

/// A 12 × 6 × 3 block (h = 1 mm) with a notch, landmark voxels labelled.
fn model() -> (Volume, HexMesh, SymCsc, LandmarkSelection) {
    let h = 1e-3;
    let mut v = Volume::new([12, 6, 3], h, [0.0, 0.0, 0.0]).unwrap();
    for k in 0..3 {
        for j in 0..6 {
            for i in 0..12 {
                let notch = (4..8).contains(&i) && j >= 5;
                if !notch {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    for l in LANDMARK_VOXELS {
        let idx = v.index(l[0], l[1], l[2]);
        v.labels[idx] = LANDMARK;
    }
    let mesh = HexMesh::from_volume(&v).unwrap();
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let pts: Vec<[f64; 3]> = LANDMARK_VOXELS.iter().map(|&l| v.voxel_centre(l)).collect();
    let sel = LandmarkSelection::from_points(&mesh, &v, &pts).unwrap();
    (v, mesh, k, sel)
}

fn random_d(rng: &mut Rng, l: usize) -> Vec<f64> {
    (0..3 * l).map(|_| 2e-4 * rng.next()).collect()
}

/// Random SPD inverse covariances: S_r = A Aᵀ + 0.1 I, entries of A in [−1, 1].
fn random_spd(rng: &mut Rng, l: usize) -> Weights {
    let blocks: Vec<[[f64; 3]; 3]> = (0..l)
        .map(|_| {
            let a: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.next()));
            std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    (0..3).map(|q| a[i][q] * a[j][q]).sum::<f64>() + if i == j { 0.1 } else { 0.0 }
                })
            })
        })
        .collect();
    Weights::from_inverse_covariances(&blocks).unwrap()
}

fn rel_max(a: &[f64], b: &[f64]) -> f64 {
    let d = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    d / b.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// A fit to a subset of the landmarks, prepared from the operator built on all of them
/// (Schur complement, `deform::fit::sweep`), equals the full solve with the subset's
/// own H and Θ = θ·trace(K)/(n·l_s); its RMS, strain energy and HU are those of that U.
#[test]
fn landmark_subset_equals_full_solve_on_the_subset() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let order = nested_dissection_dofs(&mesh);
    let mut rng = Rng(11);
    for seen in [
        vec![0, 2, 3, 5, 7],
        vec![1, 4, 6],
        (0..sel.len()).collect::<Vec<_>>(),
    ] {
        let elements: Vec<usize> = seen.iter().map(|&r| sel.elements[r]).collect();
        let sub = LandmarkSelection::from_elements(&mesh, &elements).unwrap();
        let d = random_d(&mut rng, seen.len());
        for (name, s) in [
            ("S = I", Weights::Identity),
            ("random SPD", random_spd(&mut rng, seen.len())),
        ] {
            let sw = ls.prepare_subset(&seen, &s).unwrap();
            for (theta, tol) in [(1e-3, 1e-8), (1.0, 1e-8), (1e3, 1e-8), (1e5, 1e-6)] {
                let full = solve_full(&k, &sub, &s, &d, theta, Some(&order), Par::Seq).unwrap();
                let mut ws = Workspace::default();
                let ev = ls.evaluate_sweep(theta, &sw, &d, &mut ws).unwrap();
                let mut u = vec![0.0; k.n];
                ls.displacement(&ws.g, &mut u);
                let err = rel_max(&u, &full);
                eprintln!("subset {seen:?} {name} θ = {theta:e}: rel. max error {err:.2e}");
                assert!(err <= tol, "subset {seen:?} {name} θ = {theta}: {err:e}");
                // HU at every landmark (seen and unseen) is H applied to U.
                let mut hu = vec![0.0; 3 * sel.len()];
                sel.apply(&full, &mut hu);
                assert!(rel_max(&ws.hu, &hu) <= tol);
                // RMS over the seen landmarks and ½UᵀKU, computed from the full U.
                let mut hs = vec![0.0; 3 * seen.len()];
                sub.apply(&full, &mut hs);
                let rms = (hs.iter().zip(&d).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
                    / seen.len() as f64)
                    .sqrt();
                assert!((ev.rms_landmarks_m - rms).abs() <= 1e-6 * rms.max(1e-12));
                // ½UᵀKU of a nearly rigid U (small θ) carries the rounding of its rigid
                // part, ~ε·max|K|·|U|²: allow that on top of a relative 1e-7.
                let energy = 0.5 * k.quadratic_form(&full);
                let kmax = k.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let u2: f64 = full.iter().map(|v| v * v).sum();
                assert!(
                    (ev.strain_energy - energy).abs() <= 1e-7 * energy + 1e-13 * kmax * u2,
                    "energy {} vs {energy}",
                    ev.strain_energy
                );
            }
        }
    }
}

/// A subset must itself fix the rigid motions, and its indices must be valid.
#[test]
fn degenerate_landmark_subsets_are_refused() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let too_few = ls.prepare_subset(&[0, 3], &Weights::Identity).unwrap_err();
    assert!(matches!(
        too_few,
        DeformError::Fit(FitError::TooFewLandmarks { count: 2 })
    ));
    // Landmarks 0, 3 and 6 lie at (1,1,0), (2,5,2), (0,3,1) mm: not collinear, fine;
    // unsorted or out-of-range indices are not.
    assert!(ls.prepare_subset(&[0, 3, 6], &Weights::Identity).is_ok());
    assert!(ls.prepare_subset(&[3, 0, 6], &Weights::Identity).is_err());
    assert!(ls.prepare_subset(&[0, 3, 99], &Weights::Identity).is_err());
    // Wrong number of weight blocks for the subset.
    let mut rng = Rng(5);
    assert!(ls
        .prepare_subset(&[0, 3, 6], &random_spd(&mut rng, 4))
        .is_err());
}

#[test]
fn landmark_space_equals_full_solve() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let order = nested_dissection_dofs(&mesh);
    let mut rng = Rng(7);
    let l = sel.len();
    let d = random_d(&mut rng, l);
    for (name, s) in [
        ("S = I", Weights::Identity),
        ("random SPD", random_spd(&mut rng, l)),
    ] {
        for (theta, tol) in [(1e-3, 1e-8), (1.0, 1e-8), (1e3, 1e-8), (1e5, 1e-6)] {
            let full = solve_full(&k, &sel, &s, &d, theta, Some(&order), Par::Seq).unwrap();
            let fit = ls.solve(theta, &s, &d).unwrap();
            let mut u = vec![0.0; k.n];
            ls.displacement(&fit.g, &mut u);
            let err = rel_max(&u, &full);
            let cond = ls.condition_number(theta, &s).unwrap();
            eprintln!("{name}: θ = {theta:e}: rel. max error {err:.2e}, cond(I + CF) = {cond:.2e}");
            assert!(err <= tol, "{name} θ = {theta}: {err:e} > {tol:e}");
            // The prepared-weights sweep path gives the same U.
            let sw = ls.prepare_weights(&s).unwrap();
            let mut ws = Workspace::default();
            ls.evaluate_sweep(theta, &sw, &d, &mut ws).unwrap();
            let mut u2 = vec![0.0; k.n];
            ls.displacement(&ws.g, &mut u2);
            let err2 = rel_max(&u2, &full);
            eprintln!("    sweep path: rel. max error {err2:.2e}");
            assert!(
                err2 <= tol,
                "sweep path {name} θ = {theta}: {err2:e} > {tol:e}"
            );
            // HU = F g agrees with H applied to the full U.
            let mut hu = vec![0.0; 3 * l];
            sel.apply(&full, &mut hu);
            assert!(rel_max(&fit.hu, &hu) <= tol);
        }
    }
}

#[test]
fn full_solve_with_amd_and_nested_dissection_agree() {
    let (_, mesh, k, sel) = model();
    let mut rng = Rng(3);
    let d = random_d(&mut rng, sel.len());
    let a = solve_full(&k, &sel, &Weights::Identity, &d, 10.0, None, Par::Seq).unwrap();
    let order = nested_dissection_dofs(&mesh);
    let b = solve_full(
        &k,
        &sel,
        &Weights::Identity,
        &d,
        10.0,
        Some(&order),
        Par::Seq,
    )
    .unwrap();
    assert!(rel_max(&a, &b) < 1e-10);
    // The full solution satisfies (K + ΘHᵀH)U = ΘHᵀD, checked with K's own mat-vec.
    let big = 10.0 * deform::fit::theta_scale(&k, sel.len());
    let mut r = vec![0.0; k.n];
    k.mul_vec(&a, &mut r);
    let mut hu = vec![0.0; 3 * sel.len()];
    sel.apply(&a, &mut hu);
    let diff: Vec<f64> = hu.iter().zip(&d).map(|(x, y)| big * (x - y)).collect();
    sel.apply_transpose_add(&diff, &mut r);
    let scale = k.val.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        * a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(r.iter().all(|v| v.abs() < 1e-10 * scale));
}

#[test]
fn nested_dissection_is_a_permutation_with_less_fill_than_natural_order() {
    let mut v = Volume::new([16, 16, 4], 1e-3, [0.0; 3]).unwrap();
    v.labels.iter_mut().for_each(|l| *l = TISSUE);
    let mesh = HexMesh::from_volume(&v).unwrap();
    let mut k = assemble_stiffness(&mesh, Material::default()).unwrap();
    for d in 0..k.n {
        let p = k.position(d, d).unwrap();
        k.val[p] *= 1.0 + 1e-3; // make it SPD
    }
    let nd = nested_dissection_dofs(&mesh);
    let mut seen = vec![false; k.n];
    for &x in &nd {
        assert!(!seen[x]);
        seen[x] = true;
    }
    let natural: Vec<usize> = (0..k.n).collect();
    let f_nd = SparseCholesky::new(&k, Some(&nd), Par::Seq)
        .unwrap()
        .factor_len();
    let f_nat = SparseCholesky::new(&k, Some(&natural), Par::Seq)
        .unwrap()
        .factor_len();
    let f_amd = SparseCholesky::new(&k, None, Par::Seq)
        .unwrap()
        .factor_len();
    eprintln!("fill (values of L), 16×16×4 block: ND {f_nd}, AMD {f_amd}, natural {f_nat}");
    assert!(f_nd < f_nat);
}

/// On a thin curved wall (a half cylinder of radius 40 voxels, wall 3 voxels, 24 high:
/// the shape class of an ear) the geometric nested dissection gives less fill than
/// faer's AMD, an independent ordering (symbolic analysis only). (At a tenth of this
/// size AMD wins, as minimum degree does on small, nearly 2-D problems.)
#[test]
fn nested_dissection_beats_amd_on_a_thin_curved_wall() {
    let (r, n, height) = (40.0, 84, 24);
    let mut v = Volume::new([n, n / 2 + 2, height], 1e-3, [0.0; 3]).unwrap();
    for k in 0..height {
        for j in 0..n / 2 + 2 {
            for i in 0..n {
                let (x, y) = (i as f64 + 0.5 - n as f64 / 2.0, j as f64 + 0.5);
                let rho = (x * x + y * y).sqrt();
                if rho <= r && rho > r - 3.0 {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    let mesh = HexMesh::from_volume(&v).unwrap();
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let nd = nested_dissection_dofs(&mesh);
    let f_nd = deform::fit::cholesky::symbolic_factor_len(&k, Some(&nd)).unwrap();
    let f_amd = deform::fit::cholesky::symbolic_factor_len(&k, None).unwrap();
    eprintln!(
        "fill (values of L), half-cylinder wall, {} dofs: ND {f_nd}, AMD {f_amd}",
        k.n
    );
    assert!(f_nd < f_amd, "ND {f_nd} vs AMD {f_amd}");
}

/// The six null-space modes of K evaluated at the nodes.
fn rigid_mode(mode: usize, x: [f64; 3]) -> [f64; 3] {
    let c = [6e-3, 3e-3, 1.5e-3];
    let x = [x[0] - c[0], x[1] - c[1], x[2] - c[2]];
    match mode {
        0..=2 => {
            let mut t = [0.0; 3];
            t[mode] = 1e-4;
            t
        }
        _ => {
            let mut w = [0.0; 3];
            w[mode - 3] = 0.02;
            [
                w[1] * x[2] - w[2] * x[1],
                w[2] * x[0] - w[0] * x[2],
                w[0] * x[1] - w[1] * x[0],
            ]
        }
    }
}

#[test]
fn rigid_modes_reproduced_exactly_with_zero_energy() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(11);
    let s_spd = random_spd(&mut rng, sel.len());
    let d_elastic = random_d(&mut rng, sel.len());
    let kmax = k.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for mode in 0..6 {
        let r: Vec<f64> = mesh
            .nodes
            .iter()
            .flat_map(|&x| rigid_mode(mode, x))
            .collect();
        let mut d = vec![0.0; 3 * sel.len()];
        sel.apply(&r, &mut d);
        for s in [&Weights::Identity, &s_spd] {
            for theta in [1e-6, 1e-3, 1.0, 1e3, 1e6] {
                let fit = ls.solve(theta, s, &d).unwrap();
                let mut u = vec![0.0; k.n];
                ls.displacement(&fit.g, &mut u);
                let err = rel_max(&u, &r);
                assert!(
                    err < 1e-9,
                    "mode {mode} θ = {theta}: U differs from the mode by {err:e}"
                );
                let e_full = 0.5 * k.quadratic_form(&u);
                let unorm2: f64 = u.iter().map(|v| v * v).sum();
                assert!(
                    e_full.abs() < 1e-12 * kmax * unorm2,
                    "mode {mode}: ½UᵀKU = {e_full:e}"
                );
                // the landmark-space energy is zero relative to a non-rigid fit's energy
                let sw = ls.prepare_weights(s).unwrap();
                let mut ws = Workspace::default();
                let ev = ls.evaluate_sweep(theta, &sw, &d, &mut ws).unwrap();
                let mut u2 = vec![0.0; k.n];
                ls.displacement(&ws.g, &mut u2);
                assert!(
                    rel_max(&u2, &r) < 1e-9,
                    "sweep path, mode {mode} θ = {theta}: {:e}",
                    rel_max(&u2, &r)
                );
                let e_ls = ls.strain_energy(&fit.g);
                let e_sweep = ev.strain_energy;
                // reference: a non-rigid fit at θ = 1 with D of the same size
                let dn = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                let en = d_elastic.iter().map(|v| v * v).sum::<f64>().sqrt();
                let de: Vec<f64> = d_elastic.iter().map(|v| v * dn / en).collect();
                let fit2 = ls.solve(1.0, s, &de).unwrap();
                let e_ref = ls.strain_energy(&fit2.g);
                assert!(
                    e_ls.abs() < 1e-9 * e_ref,
                    "mode {mode} θ={theta}: {e_ls:e} vs {e_ref:e}"
                );
                assert!(
                    e_sweep.abs() < 1e-9 * e_ref,
                    "sweep: mode {mode} θ={theta}: {e_sweep:e} vs {e_ref:e}"
                );
            }
        }
    }
}

/// S-weighted least-squares rigid fit of D at the landmark centres (6×6 normal
/// equations), evaluated at the nodes.
fn rigid_fit(mesh: &HexMesh, sel: &LandmarkSelection, s: &Weights, d: &[f64]) -> Vec<f64> {
    let mut n = Mat::<f64>::zeros(6, 6);
    let mut b = Mat::<f64>::zeros(6, 1);
    for (r, c) in sel.centres.iter().enumerate() {
        // r(c) = a + ω × c = G p with G = [I | −[c]×]
        let g = [
            [1.0, 0.0, 0.0, 0.0, c[2], -c[1]],
            [0.0, 1.0, 0.0, -c[2], 0.0, c[0]],
            [0.0, 0.0, 1.0, c[1], -c[0], 0.0],
        ];
        let sr = s.block(r);
        for i in 0..6 {
            for j in 0..6 {
                for a in 0..3 {
                    for q in 0..3 {
                        n[(i, j)] += g[a][i] * sr[a][q] * g[q][j];
                    }
                }
            }
            for a in 0..3 {
                for q in 0..3 {
                    b[(i, 0)] += g[a][i] * sr[a][q] * d[3 * r + q];
                }
            }
        }
    }
    let p = n.partial_piv_lu().solve(&b);
    mesh.nodes
        .iter()
        .flat_map(|x| {
            let w = [p[(3, 0)], p[(4, 0)], p[(5, 0)]];
            [
                p[(0, 0)] + w[1] * x[2] - w[2] * x[1],
                p[(1, 0)] + w[2] * x[0] - w[0] * x[2],
                p[(2, 0)] + w[0] * x[1] - w[1] * x[0],
            ]
        })
        .collect()
}

#[test]
fn theta_to_zero_gives_rigid_fit_and_no_deformation() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(5);
    let d = random_d(&mut rng, sel.len());
    let s = random_spd(&mut rng, sel.len());
    for w in [Weights::Identity, s] {
        let mut ws = Workspace::default();
        let e1 = ls.evaluate(1.0, &w, &d, &mut ws).unwrap().strain_energy;
        let e0 = ls.evaluate(1e-8, &w, &d, &mut ws).unwrap().strain_energy;
        assert!(
            e0.abs() < 1e-6 * e1,
            "energy {e0:e} at θ = 1e-8 vs {e1:e} at θ = 1"
        );
        let mut u = vec![0.0; k.n];
        ls.displacement(&ws.g, &mut u);
        let rigid = rigid_fit(&mesh, &sel, &w, &d);
        let err = rel_max(&u, &rigid);
        assert!(
            err < 1e-5,
            "θ → 0: U differs from the rigid least-squares fit by {err:e}"
        );
    }
}

#[test]
fn rms_decreases_monotonically_to_zero_as_theta_grows() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(9);
    let d = random_d(&mut rng, sel.len());
    let d_rms = (d.iter().map(|v| v * v).sum::<f64>() / sel.len() as f64).sqrt();
    let mut ws = Workspace::default();
    let sweep = ls.prepare_weights(&Weights::Identity).unwrap();
    let mut prev_rms = f64::INFINITY;
    let mut prev_e = 0.0;
    for p in -4..=8 {
        let theta = 10f64.powi(p);
        let ev = ls.evaluate(theta, &Weights::Identity, &d, &mut ws).unwrap();
        let mut ws2 = Workspace::default();
        let ev2 = ls.evaluate_sweep(theta, &sweep, &d, &mut ws2).unwrap();
        assert!(
            (ev2.rms_landmarks_m - ev.rms_landmarks_m).abs()
                <= 1e-9 * d_rms + 1e-6 * ev.rms_landmarks_m
        );
        assert!(
            (ev2.strain_energy - ev.strain_energy).abs() <= 1e-7 * ev.strain_energy,
            "θ = {theta}: sweep energy {:e} vs {:e}",
            ev2.strain_energy,
            ev.strain_energy
        );
        assert!(
            ev.rms_landmarks_m < prev_rms,
            "RMS not decreasing at θ = {theta}"
        );
        assert!(
            ev.strain_energy > prev_e,
            "energy not increasing at θ = {theta}"
        );
        // cross-check the landmark-space RMS with H applied to the full U
        let mut u = vec![0.0; k.n];
        ls.displacement(&ws.g, &mut u);
        let mut hu = vec![0.0; d.len()];
        sel.apply(&u, &mut hu);
        let rms_full = (hu.iter().zip(&d).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
            / sel.len() as f64)
            .sqrt();
        assert!((rms_full - ev.rms_landmarks_m).abs() <= 1e-8 * d_rms + 1e-6 * rms_full);
        // ½UᵀKU from the full vector carries round-off ~ ε‖K‖‖U‖² (U is mostly rigid
        // at small θ), so allow that besides a relative 1e-7.
        let e_full = 0.5 * k.quadratic_form(&u);
        let kmax = k.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let u2: f64 = u.iter().map(|v| v * v).sum();
        let tol = 1e-7 * e_full.abs() + 1e-13 * kmax * u2;
        assert!(
            (e_full - ev.strain_energy).abs() <= tol,
            "θ = {theta}: {e_full:e} vs {:e}",
            ev.strain_energy
        );
        prev_rms = ev.rms_landmarks_m;
        prev_e = ev.strain_energy;
    }
    assert!(
        prev_rms < 1e-5 * d_rms,
        "RMS at θ = 1e8: {prev_rms:e} (|D| rms {d_rms:e})"
    );
}

#[test]
fn projected_quadratic_form_matches_full_vector() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(21);
    let d = random_d(&mut rng, sel.len());
    let fit = ls.solve(3.0, &Weights::Identity, &d).unwrap();
    let mut u = vec![0.0; k.n];
    ls.displacement(&fit.g, &mut u);
    // M = K restricted to the dofs with x ≤ 4 mm (a "surface-like" partial operator).
    let keep: Vec<bool> = (0..k.n)
        .map(|dof| mesh.nodes[dof / 3][0] <= 4e-3 + 1e-12)
        .collect();
    let mut m = k.clone();
    for c in 0..m.n {
        for p in m.col_ptr[c]..m.col_ptr[c + 1] {
            if !(keep[c] && keep[m.row_idx[p]]) {
                m.val[p] = 0.0;
            }
        }
    }
    let q = ls.project(&m).unwrap();
    let a = quadratic_form(&q, &fit.g);
    let b = m.quadratic_form(&u);
    assert!((a - b).abs() < 1e-9 * b.abs(), "{a:e} vs {b:e}");
    let qk = ls.project(&k).unwrap();
    let e = 0.5 * quadratic_form(&qk, &fit.g);
    assert!((e - ls.strain_energy(&fit.g)).abs() < 1e-8 * e);
}

#[test]
fn amd_and_nd_landmark_space_agree() {
    let (_, mesh, k, sel) = model();
    let a = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let b = LandmarkSpace::build(
        &mesh,
        &k,
        &sel,
        LandmarkSpaceParams {
            ordering: Ordering::Amd,
            c_factor: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    let mut rng = Rng(1);
    let d = random_d(&mut rng, sel.len());
    let (fa, fb) = (
        a.solve(2.0, &Weights::Identity, &d).unwrap(),
        b.solve(2.0, &Weights::Identity, &d).unwrap(),
    );
    let (mut ua, mut ub) = (vec![0.0; k.n], vec![0.0; k.n]);
    a.displacement(&fa.g, &mut ua);
    b.displacement(&fb.g, &mut ub);
    assert!(rel_max(&ua, &ub) < 1e-9, "different c must give the same U");
}

fn fit_err(e: DeformError) -> FitError {
    match e {
        DeformError::Fit(f) => f,
        other => panic!("expected a fit error, got {other}"),
    }
}

#[test]
fn degenerate_input_is_a_typed_error() {
    let (v, mesh, k, sel) = model();
    let e = |i: usize, j: usize, kk: usize| {
        mesh.element_voxel
            .binary_search(&v.index(i, j, kk))
            .unwrap()
    };
    // fewer than 3 landmarks
    let r = LandmarkSelection::from_elements(&mesh, &[e(0, 0, 0), e(3, 3, 1)]);
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::TooFewLandmarks { count: 2 }
    ));
    // collinear landmarks
    let r =
        LandmarkSelection::from_elements(&mesh, &[e(0, 0, 0), e(3, 0, 0), e(9, 0, 0), e(6, 0, 0)]);
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::CollinearLandmarks { .. }
    ));
    // outside the grid, and in an air voxel (the notch)
    let pts = [
        v.voxel_centre([0, 0, 0]),
        v.voxel_centre([5, 5, 1]),
        [0.5e-3, 0.5e-3, 9.0],
    ];
    let r = LandmarkSelection::from_points(
        &mesh,
        &v,
        &pts[..2]
            .iter()
            .chain(&pts[..1])
            .cloned()
            .collect::<Vec<_>>(),
    );
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::LandmarkOutsideMesh { landmark: 1, .. }
    ));
    let r = LandmarkSelection::from_points(&mesh, &v, &[pts[0], pts[0], pts[2]]);
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::LandmarkOutsideMesh { landmark: 2, .. }
    ));
    let r = LandmarkSelection::from_points(&mesh, &v, &[pts[0], [f64::NAN, 0.0, 0.0], pts[0]]);
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::NonFinite { index: 1, .. }
    ));
    // NaN displacement, bad θ, wrong length, non-SPD weights
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut d = vec![1e-5; 3 * sel.len()];
    d[4] = f64::NAN;
    assert!(matches!(
        fit_err(ls.solve(1.0, &Weights::Identity, &d).unwrap_err()),
        FitError::NonFinite { index: 4, .. }
    ));
    assert!(matches!(
        fit_err(solve_full(&k, &sel, &Weights::Identity, &d, 1.0, None, Par::Seq).unwrap_err()),
        FitError::NonFinite { .. }
    ));
    d[4] = 0.0;
    for theta in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            fit_err(ls.solve(theta, &Weights::Identity, &d).unwrap_err()),
            FitError::BadTheta { .. }
        ));
        assert!(matches!(
            fit_err(
                solve_full(&k, &sel, &Weights::Identity, &d, theta, None, Par::Seq).unwrap_err()
            ),
            FitError::BadTheta { .. }
        ));
    }
    assert!(matches!(
        fit_err(ls.solve(1.0, &Weights::Identity, &d[1..]).unwrap_err()),
        FitError::DimensionMismatch { .. }
    ));
    let bad = [[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]];
    assert!(matches!(
        fit_err(Weights::from_covariances(&bad).unwrap_err()),
        FitError::BadWeights { landmark: 0, .. }
    ));
    assert!(matches!(
        fit_err(
            ls.solve(1.0, &Weights::from_covariances(&[bad[0]; 0]).unwrap(), &d)
                .unwrap_err()
        ),
        FitError::DimensionMismatch { .. }
    ));
}

#[test]
fn disconnected_part_without_landmarks_fails_factorisation() {
    // Two separate blocks; all landmarks in the first: K₀ stays singular on the second.
    let mut v = Volume::new([9, 3, 3], 1e-3, [0.0; 3]).unwrap();
    for kk in 0..3 {
        for j in 0..3 {
            for i in (0..4).chain(6..9) {
                let idx = v.index(i, j, kk);
                v.labels[idx] = TISSUE;
            }
        }
    }
    let mesh = HexMesh::from_volume(&v).unwrap();
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let pts = [
        v.voxel_centre([0, 0, 0]),
        v.voxel_centre([3, 0, 2]),
        v.voxel_centre([1, 2, 1]),
    ];
    let sel = LandmarkSelection::from_points(&mesh, &v, &pts).unwrap();
    let r = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default());
    assert!(matches!(
        fit_err(r.unwrap_err()),
        FitError::Factorization(_)
    ));
}

#[test]
fn reference_distance_matches_the_formed_displacement() {
    let (_, mesh, k, sel) = model();
    let l = sel.len();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(11);
    let u_ref: Vec<f64> = (0..3 * mesh.node_count())
        .map(|_| 1e-4 * rng.next())
        .collect();
    let dist = deform::fit::ReferenceDistance::new(&ls, &u_ref).unwrap();
    let mut u = vec![0.0; 3 * mesh.node_count()];
    for theta in [1e-2, 1.0, 1e3] {
        let d = random_d(&mut rng, l);
        let fit = ls.solve(theta, &Weights::Identity, &d).unwrap();
        ls.displacement(&fit.g, &mut u);
        let direct = (u
            .chunks(3)
            .zip(u_ref.chunks(3))
            .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>())
            .sum::<f64>()
            / mesh.node_count() as f64)
            .sqrt();
        let via_gram = dist.rms(&fit.g);
        assert!(
            (via_gram - direct).abs() <= 1e-9 * direct,
            "θ = {theta}: {via_gram} vs {direct}"
        );
    }
    // The reference itself (u_ref = Φg) is at distance zero.
    let g: Vec<f64> = (0..3 * l).map(|_| 1e-4 * rng.next()).collect();
    ls.displacement(&g, &mut u);
    let self_dist = deform::fit::ReferenceDistance::new(&ls, &u).unwrap();
    let scale = (u.iter().map(|x| x * x).sum::<f64>() / mesh.node_count() as f64).sqrt();
    assert!(self_dist.rms(&g) <= 1e-7 * scale);
    assert!(deform::fit::ReferenceDistance::new(&ls, &u[1..]).is_err());
}

/// Determinism (DESIGN.md): the landmark-space operator — nested-dissection Cholesky,
/// the 3l-column block solve and F — is bit-identical whatever the thread count: the
/// default parameters (sequential factorisation, column blocks over the pool) in pools
/// of 1, 2, 3 and 4 threads, and `Par::rayon(t)` on this small model (a 40 × 24 × 6
/// slab, 7 k nodes, 24 landmarks), where faer's kernels do not split yet. (On the
/// phantom `Par::rayon(t)` does depend on t: issue 19.)
#[test]
fn landmark_space_is_bit_identical_across_thread_counts() {
    let h = 1e-3;
    let dims = [40, 24, 6];
    let mut v = Volume::new(dims, h, [0.0; 3]).unwrap();
    v.labels.iter_mut().for_each(|l| *l = TISSUE);
    let mut rng = Rng(5);
    let mut pts = Vec::new();
    for _ in 0..24 {
        let ijk = [0, 1, 2].map(|a| ((rng.next() * 0.5 + 0.5) * (dims[a] as f64 - 1.0)) as usize);
        let idx = v.index(ijk[0], ijk[1], ijk[2]);
        if v.labels[idx] != LANDMARK {
            v.labels[idx] = LANDMARK;
            pts.push(v.voxel_centre(ijk));
        }
    }
    let mesh = HexMesh::from_volume(&v).unwrap();
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let sel = LandmarkSelection::from_points(&mesh, &v, &pts).unwrap();
    let build = |par: Par| {
        let params = LandmarkSpaceParams {
            par,
            ..LandmarkSpaceParams::default()
        };
        LandmarkSpace::build(&mesh, &k, &sel, params).unwrap()
    };
    let reference = build(Par::Seq);
    let bits = |ls: &LandmarkSpace| -> Vec<u64> {
        let phi = ls.phi();
        let mut b: Vec<u64> = (0..phi.ncols())
            .flat_map(|j| {
                phi.col_as_slice(j)
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect();
        b.extend(ls.f().iter().map(|x| x.to_bits()));
        b
    };
    let want = bits(&reference);
    for threads in [1, 2, 3, 4] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let got = pool.install(|| bits(&build(Par::rayon(threads))));
        assert!(
            got == want,
            "{threads} threads: Φ or F differs from the sequential build"
        );
        let default = pool.install(|| {
            bits(&LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap())
        });
        assert!(
            default == want,
            "{threads} threads: the default build differs from the sequential one"
        );
    }
}

/// `tr(A(θ)Σ)` from the prepared sweep equals the trace formed from the dense influence
/// matrix `A` (column j = H_s U for the unit displacement e_j, each by the reference full
/// solve), for identity and random SPD weights and a random SPD Σ.
#[test]
fn influence_trace_matches_the_dense_influence_matrix() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let order = nested_dissection_dofs(&mesh);
    let mut rng = Rng(23);
    let seen = vec![0, 2, 3, 5, 7];
    let elements: Vec<usize> = seen.iter().map(|&r| sel.elements[r]).collect();
    let sub = LandmarkSelection::from_elements(&mesh, &elements).unwrap();
    let ms = 3 * seen.len();
    let Weights::Blocks(sigma) = random_spd(&mut rng, seen.len()) else {
        unreachable!()
    };
    for (name, s) in [
        ("S = I", Weights::Identity),
        ("random SPD", random_spd(&mut rng, seen.len())),
    ] {
        let sw = ls.prepare_subset(&seen, &s).unwrap();
        let p = sw.noise_projections(&sigma).unwrap();
        for theta in [1e-3, 1.0, 1e3] {
            // A[i][j] = (H_s U(e_j))_i.
            let mut a = vec![vec![0.0; ms]; ms];
            for j in 0..ms {
                let mut e = vec![0.0; ms];
                e[j] = 1.0;
                let u = solve_full(&k, &sub, &s, &e, theta, Some(&order), Par::Seq).unwrap();
                let mut hs = vec![0.0; ms];
                sub.apply(&u, &mut hs);
                for i in 0..ms {
                    a[i][j] = hs[i];
                }
            }
            // tr(AΣ) = Σ_i Σ_j A[i][j] Σ[j][i], Σ block diagonal.
            let mut dense = 0.0;
            for i in 0..ms {
                for j in 0..ms {
                    if i / 3 == j / 3 {
                        dense += a[i][j] * sigma[j / 3][j % 3][i % 3];
                    }
                }
            }
            let fast = sw.influence_trace(theta, &p);
            eprintln!("{name} θ = {theta:e}: tr(AΣ) {fast:.10} vs dense {dense:.10}");
            assert!(
                (fast - dense).abs() <= 1e-8 * dense.abs(),
                "{name} θ = {theta}: {fast} vs {dense}"
            );
        }
    }
    assert!(ls
        .prepare_subset(&seen, &Weights::Identity)
        .unwrap()
        .noise_projections(&sigma[1..])
        .is_err());
}

/// Footprint landmarks (each the mean over its element and the solid voxels beside it
/// along x and y): `upper_with_hts_h` equals the dense `K + αHᵀSH` (H formed column by
/// column from `apply`), the landmark space equals the full solve, and a rigid motion of
/// the landmarks is reproduced exactly.
#[test]
fn footprint_landmarks_widen_the_pattern_and_fit_exactly() {
    let (v, mesh, k, _) = model();
    let element_of = |ijk: [i64; 3]| -> Option<usize> {
        if ijk.iter().zip(v.dims).any(|(&c, n)| c < 0 || c >= n as i64) {
            return None;
        }
        let idx = v.index(ijk[0] as usize, ijk[1] as usize, ijk[2] as usize);
        mesh.element_voxel.binary_search(&idx).ok()
    };
    let sets: Vec<Vec<usize>> = LANDMARK_VOXELS
        .iter()
        .map(|l| {
            let l = l.map(|c| c as i64);
            [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
                .iter()
                .filter_map(|o| element_of([l[0] + o[0], l[1] + o[1], l[2] + o[2]]))
                .collect()
        })
        .collect();
    assert!(sets.iter().all(|s| s.len() >= 3));
    let sel = LandmarkSelection::from_element_sets(&mesh, &sets).unwrap();
    for row in &sel.rows {
        assert!((row.iter().map(|r| r.1).sum::<f64>() - 1.0).abs() < 1e-14);
    }
    let (n, l) = (k.n, sel.len());
    let mut rng = Rng(5);
    let s = random_spd(&mut rng, l);
    // Dense H (3l × n) and K + αHᵀSH.
    let mut h = vec![vec![0.0; n]; 3 * l];
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        let mut col = vec![0.0; 3 * l];
        sel.apply(&e, &mut col);
        for i in 0..3 * l {
            h[i][j] = col[i];
        }
    }
    let alpha = 0.37 * k.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (cp, ri, va) = deform::fit::penalty::upper_with_hts_h(&k, &sel, &s, alpha);
    let mut got = vec![vec![0.0; n]; n];
    for c in 0..n {
        assert!(ri[cp[c]..cp[c + 1]].windows(2).all(|w| w[0] < w[1]));
        for p in cp[c]..cp[c + 1] {
            got[ri[p]][c] = va[p];
        }
    }
    let mut unit = vec![0.0; n];
    let mut worst = 0.0f64;
    for c in 0..n {
        unit.iter_mut().for_each(|x| *x = 0.0);
        unit[c] = 1.0;
        let mut kc = vec![0.0; n];
        k.mul_vec(&unit, &mut kc);
        for r in 0..=c {
            let mut hsh = 0.0;
            for a in 0..l {
                let blk = s.block(a);
                for i in 0..3 {
                    for j in 0..3 {
                        hsh += h[3 * a + i][r] * blk[i][j] * h[3 * a + j][c];
                    }
                }
            }
            worst = worst.max((got[r][c] - (kc[r] + alpha * hsh)).abs());
        }
    }
    assert!(
        worst <= 1e-12 * alpha,
        "upper_with_hts_h vs dense: {worst:e}"
    );
    assert!(
        ri.len() > k.upper_triangle().1.len(),
        "the footprints widen K's pattern"
    );

    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let order = nested_dissection_dofs(&mesh);
    let d = random_d(&mut rng, l);
    for theta in [1e-3, 1.0, 1e3] {
        let full = solve_full(&k, &sel, &s, &d, theta, Some(&order), Par::Seq).unwrap();
        let fit = ls.solve(theta, &s, &d).unwrap();
        let mut u = vec![0.0; n];
        ls.displacement(&fit.g, &mut u);
        let err = rel_max(&u, &full);
        assert!(
            err <= 1e-8,
            "θ = {theta}: landmark space vs full solve {err:e}"
        );
    }
    for mode in 0..6 {
        let r: Vec<f64> = mesh
            .nodes
            .iter()
            .flat_map(|&x| rigid_mode(mode, x))
            .collect();
        let mut dr = vec![0.0; 3 * l];
        sel.apply(&r, &mut dr);
        let fit = ls.solve(1.0, &s, &dr).unwrap();
        let mut u = vec![0.0; n];
        ls.displacement(&fit.g, &mut u);
        assert!(rel_max(&u, &r) < 1e-9, "mode {mode}: {:e}", rel_max(&u, &r));
    }
    assert!(LandmarkSelection::from_element_sets(&mesh, &[vec![0], vec![], vec![5]]).is_err());
}

/// Issue 15: the rigid limit θ → 0 evaluated directly (`evaluate_rigid`) is the
/// S-weighted least-squares rigid fit of the seen landmarks (6×6 normal equations,
/// independent), has zero strain energy, and its influence matrix is a projector onto
/// the 6 rigid motions (trace 6).
#[test]
fn rigid_limit_is_the_weighted_rigid_fit() {
    let (_, mesh, k, sel) = model();
    let ls = LandmarkSpace::build(&mesh, &k, &sel, LandmarkSpaceParams::default()).unwrap();
    let mut rng = Rng(31);
    let d = random_d(&mut rng, sel.len());
    let s = random_spd(&mut rng, sel.len());
    let all: Vec<usize> = (0..sel.len()).collect();
    let sw = ls.prepare_subset(&all, &s).unwrap();
    let mut ws = Workspace::default();
    let ev = ls.evaluate_rigid(&sw, &d, &mut ws).unwrap();
    assert!(
        ev.strain_energy.abs() < 1e-12,
        "energy {:e}",
        ev.strain_energy
    );
    let mut u = vec![0.0; k.n];
    ls.displacement(&ws.g, &mut u);
    let rigid = rigid_fit(&mesh, &sel, &s, &d);
    let err = rel_max(&u, &rigid);
    assert!(
        err < 1e-8,
        "rigid limit differs from the rigid fit by {err:e}"
    );
    // The limit of the sweep: θ = 1e-9 agrees to about θ's size.
    let mut ws2 = Workspace::default();
    let small = ls.evaluate_sweep(1e-9, &sw, &d, &mut ws2).unwrap();
    assert!((small.rms_landmarks_m - ev.rms_landmarks_m).abs() < 1e-6 * ev.rms_landmarks_m);
    // The rigid fit is an (S-oblique) projector of rank 6: tr(AΣ) with Σ = I is tr A = 6.
    let identity = vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]; sel.len()];
    let p = sw.noise_projections(&identity).unwrap();
    let tr = sw.influence_trace_rigid(&p);
    assert!((tr - 6.0).abs() < 1e-9, "tr(AΣ) of the rigid fit {tr}");
}
