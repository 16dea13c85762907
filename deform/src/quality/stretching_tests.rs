//! Stretching-energy tests: zero for rigid motions, closed-form values for stretched
//! flat and tilted plates, and the sparse matrix against `elasticity::SymCsc`.

use super::*;
use crate::mesh::HexMesh;
use crate::surface::tests::voxel_ball;
use crate::surface::{boundary_triangles, TriSurface};
use crate::volume::{Volume, TISSUE};
use nalgebra::{Rotation3, Vector3};

#[test]
fn surface_energy_zero_for_rigid_motions() {
    let (vol, _) = voxel_ball(4.0, 1e-4);
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let q = boundary_triangles(&mesh, |_| true);
    let k = surface_stiffness_of(&q, mesh.nodes.len()).unwrap();
    let trans: Vec<f64> = (0..mesh.nodes.len())
        .flat_map(|_| [1e-4, -2e-4, 3e-4])
        .collect();
    let e_t = surface_energy(&k, &trans).unwrap();
    // Infinitesimal rotation u = ω × x.
    let w = [1e-3, -2e-3, 5e-4];
    let rot: Vec<f64> = mesh
        .nodes
        .iter()
        .flat_map(|x| <[f64; 3]>::from(Vector3::from(w).cross(&Vector3::from(*x))))
        .collect();
    let e_r = surface_energy(&k, &rot).unwrap();
    // Scale: energy of a 1e-3 isotropic stretch, for comparison.
    let st: Vec<f64> = mesh
        .nodes
        .iter()
        .flat_map(|x| <[f64; 3]>::from(Vector3::from(*x) * (1e-3)))
        .collect();
    let e_s = surface_energy(&k, &st).unwrap();
    // "Zero" relative to the round-off scale ½ Σ |K_ij| |u_i| |u_j| of the same vector.
    let abs_form = |u: &[f64]| {
        let mut acc = 0.0;
        for c in 0..k.n {
            for p in k.col_ptr[c]..k.col_ptr[c + 1] {
                acc += (k.val[p] * u[k.row_idx[p]] * u[c]).abs();
            }
        }
        0.5 * acc
    };
    let (st_abs, sr_abs) = (abs_form(&trans), abs_form(&rot));
    eprintln!("K_srf: translation {e_t:e} (scale {st_abs:e}), rotation {e_r:e} (scale {sr_abs:e}), stretch {e_s:e}");
    assert!(
        e_t.abs() < 1e-13 * st_abs && e_r.abs() < 1e-13 * sr_abs,
        "{e_t} {e_r} {e_s}"
    );
    assert!(e_s > 0.0);
}

/// Top face of a one-voxel-thick plate under a uniform in-plane stretch
/// `u = (a (x − x₀), b (y − y₀), 0)`: each quad (area q) splits into a triangle with
/// its u axis along x (energy ½(a² + b²)·q/2) and one along the diagonal
/// (ε_u = η_v = (a + b)/2: energy ½·(a + b)²/2·q/2).
#[test]
fn surface_energy_of_stretched_flat_plate() {
    let h = 1e-4;
    let (nx, ny) = (7, 5);
    let mut v = Volume::new([nx, ny, 1], h, [0.0; 3]).unwrap();
    v.labels = vec![TISSUE; nx * ny];
    let mesh = HexMesh::from_volume(&v).unwrap();
    let top = boundary_triangles(&mesh, |q| q.iter().all(|&n| mesh.nodes[n][2] > 0.5 * h));
    assert_eq!(top.surface.triangles.len(), 2 * nx * ny);
    let k = surface_stiffness_of(&top, mesh.nodes.len()).unwrap();
    let area = (nx * ny) as f64 * h * h;
    for (a, b) in [(1e-3, 1e-3), (2e-3, -5e-4), (0.0, 1e-3)] {
        let u: Vec<f64> = mesh
            .nodes
            .iter()
            .flat_map(|x| [a * (x[0] - 3e-4), b * (x[1] - 1e-4), 0.0])
            .collect();
        let e = surface_energy(&k, &u).unwrap();
        let want = area / 2.0 * (0.5 * (a * a + b * b) + 0.25 * (a + b) * (a + b));
        assert!(
            (e - want).abs() < 1e-12 * want,
            "a {a} b {b}: {e:e} vs {want:e}"
        );
        if a == b {
            // Isotropic stretch: s² A (α = I), whatever the triangulation.
            assert!((e - a * a * area).abs() < 1e-12 * e);
        }
    }
}

/// A tilted flat triangulated plate (arbitrary plane, irregular triangles) under an
/// isotropic in-plane stretch: E = s² A.
#[test]
fn surface_energy_isotropic_stretch_tilted_plate() {
    let rot = Rotation3::new(Vector3::new(0.4, -0.9, 0.3)).into_inner();
    let (n, h) = (6, 1e-3);
    let mut pts = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            // Jittered interior points keep the plate flat but the triangles irregular.
            let jit = if i > 0 && i < n && j > 0 && j < n {
                0.2 * h * ((i * 7 + j * 3) % 5) as f64 / 5.0
            } else {
                0.0
            };
            pts.push(<[f64; 3]>::from(
                rot * Vector3::new(i as f64 * h + jit, j as f64 * h - jit, 0.0),
            ));
        }
    }
    let id = |i: usize, j: usize| i + (n + 1) * j;
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    let nodes: Vec<usize> = (0..pts.len()).collect();
    let k = surface_stiffness(&pts, &tris, &nodes, pts.len()).unwrap();
    let surf = TriSurface {
        vertices: pts.clone(),
        triangles: tris,
    };
    let s = 2e-3;
    let u: Vec<f64> = pts
        .iter()
        .flat_map(|x| <[f64; 3]>::from((Vector3::from(*x) - Vector3::from(pts[0])) * (s)))
        .collect();
    let e = surface_energy(&k, &u).unwrap();
    let want = s * s * surf.area();
    assert!((e - want).abs() < 1e-12 * want, "{e:e} vs {want:e}");
    // Out-of-plane displacement along the normal costs nothing (pure stretching measure).
    let nrm = <[f64; 3]>::from(rot * Vector3::new(0.0, 0.0, 1.0));
    let un: Vec<f64> = pts
        .iter()
        .flat_map(|_| <[f64; 3]>::from(Vector3::from(nrm) * (1e-4)))
        .collect();
    assert!(surface_energy(&k, &un).unwrap().abs() < 1e-20);
}

/// The assembled `K_srf` (symmetric: `SymCsc::from_parts` checks it) has the quadratic
/// form of its elements: uᵀK_srf u = Σ_t u_tᵀ K_t u_t over the triangles' 9 × 9
/// stiffnesses, summed here without the sparse layout.
#[test]
fn k_srf_is_the_sum_of_its_triangles() {
    let (vol, _) = voxel_ball(3.0, 1e-4);
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let q = boundary_triangles(&mesh, |_| true);
    let k = surface_stiffness_of(&q, mesh.nodes.len()).unwrap();
    let u: Vec<f64> = (0..k.n)
        .map(|i| ((i * 37 % 11) as f64 - 5.0) * 1e-6)
        .collect();
    let mut by_triangle = 0.0;
    for t in &q.surface.triangles {
        let Some((ke, _)) = triangle_stretch_stiffness(t.map(|v| q.surface.vertices[v])) else {
            continue;
        };
        let ue: Vec<f64> = t
            .iter()
            .flat_map(|&v| (0..3).map(move |a| (v, a)))
            .map(|(v, a)| u[3 * q.nodes[v] + a])
            .collect();
        for r in 0..9 {
            for c in 0..9 {
                by_triangle += ue[r] * ke[9 * r + c] * ue[c];
            }
        }
    }
    let sparse = k.quadratic_form(&u);
    assert!(by_triangle > 0.0);
    assert!(
        (sparse - by_triangle).abs() <= 1e-12 * by_triangle,
        "{sparse} {by_triangle}"
    );
}
