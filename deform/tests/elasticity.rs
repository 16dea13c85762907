//! Tests of `deform::elasticity`: element matrix against hand-derived integrals, rigid
//! modes, patch test, general path vs voxel path, determinism, cantilever convergence.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use deform::elasticity::element::{cube_stiffness, cube_vertices, hex8_stiffness, strain_at};
use deform::elasticity::{assemble_stiffness, assemble_stiffness_general, Material, SymCsc};
use deform::fit::cholesky::SparseCholesky;
use deform::mesh::HexMesh;
use deform::volume::{Volume, TISSUE};
use faer::{Mat, Par, Side};

fn block(dims: [usize; 3], h: f64) -> (Volume, HexMesh) {
    let mut v = Volume::new(dims, h, [0.1, -0.2, 0.3]).unwrap();
    v.labels.iter_mut().for_each(|l| *l = TISSUE);
    let m = HexMesh::from_volume(&v).unwrap();
    (v, m)
}

/// λ, μ for E = 1, ν = 0.3 written out by hand: λ = 0.3/(1.3·0.4), μ = 1/2.6.
const LAMBDA: f64 = 0.3 / (1.3 * 0.4);
const MU: f64 = 1.0 / 2.6;

/// Hand integrals over the cube [0,a]³ (node 0 at the origin, node 6 opposite):
/// ∫(∂N₀/∂x)² = a/9, ∫∂N₀/∂x ∂N₀/∂y = a/12, ∫∂N₀/∂x ∂N₆/∂x = −a/36, hence
/// k[0x,0x] = (λ+4μ)a/9, k[0x,0y] = (λ+μ)a/12, k[0x,6x] = −(λ+4μ)a/36.
#[test]
fn cube_matrix_matches_hand_derived_entries() {
    let lame = Material::default().lame().unwrap();
    assert!((lame.lambda - LAMBDA).abs() < 1e-15 && (lame.mu - MU).abs() < 1e-15);
    for a in [1.0, 2.0, 1e-4] {
        let k = cube_stiffness(a, lame).unwrap();
        let tol = 1e-13 * a;
        assert!(
            (k[0][0] - (LAMBDA + 4.0 * MU) * a / 9.0).abs() < tol,
            "{}",
            k[0][0]
        );
        assert!(
            (k[0][1] - (LAMBDA + MU) * a / 12.0).abs() < tol,
            "{}",
            k[0][1]
        );
        assert!((k[0][18] - (-(LAMBDA + 4.0 * MU) * a / 36.0)).abs() < tol);
        // ∂N₀/∂x ∂N₆/∂y: ∫ −(1−y)(1−z) · xz = −(1/2)(1/2)(1/6)·a → (λ+μ)-type coupling
        // k[0x,6y] = λ∫N₀,x N₆,y + μ∫N₀,y N₆,x = −(λ+μ)a/24.
        assert!(
            (k[0][19] - (-(LAMBDA + MU) * a / 24.0)).abs() < tol,
            "{}",
            k[0][19]
        );
    }
}

fn eigenvalues(k: &[[f64; 24]; 24]) -> Vec<f64> {
    let m = Mat::<f64>::from_fn(24, 24, |i, j| k[i][j]);
    m.self_adjoint_eigenvalues(Side::Lower).unwrap()
}

#[test]
fn element_matrix_symmetric_with_six_zero_eigenvalues() {
    let lame = Material::default().lame().unwrap();
    let mut distorted = cube_vertices(1.0);
    distorted[6] = [1.3, 1.2, 1.1];
    distorted[1] = [0.9, -0.1, 0.05];
    distorted[7] = [-0.2, 1.1, 0.9];
    for x in [cube_vertices(1.0), distorted] {
        let k = hex8_stiffness(&x, lame).unwrap();
        for i in 0..24 {
            for j in 0..24 {
                assert_eq!(k[i][j], k[j][i]);
            }
        }
        let ev = eigenvalues(&k);
        let max = ev[23];
        for (i, e) in ev.iter().enumerate() {
            if i < 6 {
                assert!(e.abs() < 1e-13 * max, "eigenvalue {i} = {e}");
            } else {
                assert!(*e > 1e-3 * max, "eigenvalue {i} = {e} (max {max})");
            }
        }
    }
}

#[test]
fn inverted_element_is_an_error() {
    let lame = Material::default().lame().unwrap();
    let mut x = cube_vertices(1.0);
    x.swap(0, 1);
    x.swap(3, 2);
    x.swap(4, 5);
    x.swap(7, 6);
    assert!(hex8_stiffness(&x, lame).is_err());
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

#[test]
fn general_path_equals_voxel_path_on_cubes() {
    let (_, mesh) = block([4, 3, 2], 2e-3);
    let kv = assemble_stiffness(&mesh, Material::default()).unwrap();
    let kg = assemble_stiffness_general(&mesh, Material::default()).unwrap();
    assert_eq!(kv.col_ptr, kg.col_ptr);
    assert_eq!(kv.row_idx, kg.row_idx);
    let scale = max_abs(&kv.val);
    let diff = kv
        .val
        .iter()
        .zip(&kg.val)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    assert!(diff <= 1e-14 * scale, "diff {diff:e} scale {scale:e}");
    // symmetry of the assembled matrix
    SymCsc::from_parts(kv.n, kv.col_ptr.clone(), kv.row_idx.clone(), kv.val.clone()).unwrap();
}

/// Linear field u = A x + b (A not symmetric: includes a rotation part).
fn linear_field(x: [f64; 3]) -> [f64; 3] {
    let a = [
        [1e-3, 2e-3, -5e-4],
        [-1e-3, 3e-3, 7e-4],
        [4e-4, -2e-3, -1e-3],
    ];
    let b = [1e-5, -2e-5, 3e-5];
    std::array::from_fn(|i| b[i] + a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2])
}

fn patch_test(mesh: &HexMesh, k: &SymCsc) {
    // Expected engineering strain: sym(A).
    let a = [
        [1e-3, 2e-3, -5e-4],
        [-1e-3, 3e-3, 7e-4],
        [4e-4, -2e-3, -1e-3],
    ];
    let want = [
        a[0][0],
        a[1][1],
        a[2][2],
        a[1][2] + a[2][1],
        a[0][2] + a[2][0],
        a[0][1] + a[1][0],
    ];
    let mut u = vec![0.0; 3 * mesh.node_count()];
    for (p, x) in mesh.nodes.iter().enumerate() {
        u[3 * p..3 * p + 3].copy_from_slice(&linear_field(*x));
    }
    for e in &mesh.elements {
        let x: [[f64; 3]; 8] = std::array::from_fn(|i| mesh.nodes[e[i]]);
        let ue: [[f64; 3]; 8] = std::array::from_fn(|i| linear_field(mesh.nodes[e[i]]));
        for xi in [[0.0, 0.0, 0.0], [-0.77, 0.3, 0.9], [0.5, -0.5, -0.2]] {
            let s = strain_at(&x, &ue, xi).unwrap();
            for c in 0..6 {
                assert!(
                    (s[c] - want[c]).abs() < 1e-10 * 3e-3,
                    "strain {c}: {} vs {}",
                    s[c],
                    want[c]
                );
            }
        }
    }
    // Interior nodes carry no force under a constant stress field.
    let mut f = vec![0.0; u.len()];
    k.mul_vec(&u, &mut f);
    let bnd: std::collections::HashSet<usize> =
        mesh.boundary_faces().iter().flat_map(|b| b.nodes).collect();
    let scale = max_abs(&f);
    assert!(scale > 0.0);
    let mut interior = 0;
    for p in 0..mesh.node_count() {
        if !bnd.contains(&p) {
            interior += 1;
            for d in 0..3 {
                assert!(
                    f[3 * p + d].abs() < 1e-10 * scale,
                    "node {p}: {}",
                    f[3 * p + d]
                );
            }
        }
    }
    assert!(interior > 0);
}

#[test]
fn patch_test_voxel_and_distorted_meshes() {
    let (_, mesh) = block([4, 4, 3], 1e-3);
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    patch_test(&mesh, &k);
    // Distort the interior nodes (general path, non-affine elements).
    let mut m2 = mesh.clone();
    m2.voxel_size_m = None;
    let bnd: std::collections::HashSet<usize> =
        m2.boundary_faces().iter().flat_map(|b| b.nodes).collect();
    for p in 0..m2.node_count() {
        if !bnd.contains(&p) {
            let s = (p as f64 * 0.7).sin();
            m2.nodes[p][0] += 0.2e-3 * s;
            m2.nodes[p][1] -= 0.15e-3 * (p as f64 * 1.3).cos();
            m2.nodes[p][2] += 0.1e-3 * s;
        }
    }
    let k2 = assemble_stiffness(&m2, Material::default()).unwrap();
    patch_test(&m2, &k2);
}

#[test]
fn rigid_motions_have_zero_energy() {
    let (_, mesh) = block([5, 3, 2], 1e-3);
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let knorm = max_abs(&k.val);
    for mode in 0..6 {
        let mut u = vec![0.0; k.n];
        for (p, x) in mesh.nodes.iter().enumerate() {
            let v = match mode {
                0..=2 => {
                    let mut t = [0.0; 3];
                    t[mode] = 1.0;
                    t
                }
                // infinitesimal rotation ω × x
                _ => {
                    let mut w = [0.0; 3];
                    w[mode - 3] = 1.0;
                    [
                        w[1] * x[2] - w[2] * x[1],
                        w[2] * x[0] - w[0] * x[2],
                        w[0] * x[1] - w[1] * x[0],
                    ]
                }
            };
            u[3 * p..3 * p + 3].copy_from_slice(&v);
        }
        let e = 0.5 * k.quadratic_form(&u);
        let unorm2: f64 = u.iter().map(|v| v * v).sum();
        assert!(
            e.abs() < 1e-14 * knorm * unorm2,
            "mode {mode}: energy {e:e}"
        );
    }
}

#[test]
fn assembly_bit_identical_across_thread_counts() {
    let (_, mesh) = block([7, 5, 3], 1e-3);
    let run = |threads: usize, general: bool| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                if general {
                    assemble_stiffness_general(&mesh, Material::default()).unwrap()
                } else {
                    assemble_stiffness(&mesh, Material::default()).unwrap()
                }
            })
    };
    for general in [false, true] {
        let a = run(1, general);
        let b = run(3, general);
        assert_eq!(a.col_ptr, b.col_ptr);
        assert!(a
            .val
            .iter()
            .zip(&b.val)
            .all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

/// Cantilever, L/h = 10, square section h × h, clamped at x = 0, total shear P along z
/// on the tip face (consistent nodal loads). Tip deflection δ = fᵀu / P compared with
/// Timoshenko δ = PL³/(3EI) + PL/(κGA), κ = 10(1+ν)/(12+11ν).
fn cantilever_ratio(nt: usize) -> f64 {
    let hh = 1.0;
    let el = hh / nt as f64;
    let (_, mesh) = {
        let mut v = Volume::new([10 * nt, nt, nt], el, [0.0; 3]).unwrap();
        v.labels.iter_mut().for_each(|l| *l = TISSUE);
        let m = HexMesh::from_volume(&v).unwrap();
        (v, m)
    };
    let k = assemble_stiffness(&mesh, Material::default()).unwrap();
    let len = 10.0 * hh;
    let p_total = 1.0;
    let mut f = vec![0.0; k.n];
    let mut keep = vec![true; k.n];
    for (p, x) in mesh.nodes.iter().enumerate() {
        if x[0].abs() < 1e-9 {
            keep[3 * p..3 * p + 3].iter_mut().for_each(|v| *v = false);
        }
    }
    for b in mesh.boundary_faces() {
        if b.nodes
            .iter()
            .all(|&p| (mesh.nodes[p][0] - len).abs() < 1e-9)
        {
            for &p in &b.nodes {
                f[3 * p + 2] += p_total * el * el / 4.0 / (hh * hh);
            }
        }
    }
    let kf = k.submatrix(&keep);
    let mut rhs: Vec<f64> = (0..k.n).filter(|&d| keep[d]).map(|d| f[d]).collect();
    let chol = SparseCholesky::new(&kf, None, Par::Seq).unwrap();
    let ff = rhs.clone();
    chol.solve_vec(&mut rhs, Par::Seq);
    let delta: f64 = ff.iter().zip(&rhs).map(|(a, b)| a * b).sum::<f64>() / p_total;
    let nu: f64 = 0.3;
    let (e, g) = (1.0, 1.0 / (2.0 * (1.0 + nu)));
    let i = hh.powi(4) / 12.0;
    let kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
    let timo = p_total * len.powi(3) / (3.0 * e * i) + p_total * len / (kappa * g * hh * hh);
    delta / timo
}

#[test]
fn cantilever_converges_toward_timoshenko() {
    let reference = [0.643, 0.869, 0.958, 0.984];
    let mut prev = 0.0;
    let mut ratios = Vec::new();
    for (k, nt) in [1usize, 2, 4, 8].into_iter().enumerate() {
        let r = cantilever_ratio(nt);
        eprintln!(
            "cantilever: {nt} elements through thickness: δ/δ_Timoshenko = {r:.4} (reference 2×2×2 run {:.3})",
            reference[k]
        );
        assert!(r > prev, "not monotone: {r} after {prev}");
        // Same discretisation as the independent reference run (2×2×2 Gauss is exact for
        // cubes, as is 27-point): agree to its 3 printed digits.
        assert!(
            (r - reference[k]).abs() < 1.5e-3,
            "{r} vs reference {}",
            reference[k]
        );
        prev = r;
        ratios.push(r);
    }
    assert!(
        ratios[0] < 0.8,
        "1 element should lock in shear, got {}",
        ratios[0]
    );
    assert!(
        ratios[3] > 0.97 && ratios[3] < 1.01,
        "8 elements: {}",
        ratios[3]
    );
}
