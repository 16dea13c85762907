//! Surface tests: closedness of the marching surface, embedding exactness for affine
//! fields, the A.3.1 sign rules and the A.3.3 sweep on synthetic shapes.

use super::*;
use crate::mesh::HexMesh;
use crate::volume::{Volume, TISSUE};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::HashMap;

/// Voxelised ball: voxels whose centre is within `r` voxels of the grid centre.
pub(crate) fn voxel_ball(r: f64, h: f64) -> (Volume, [f64; 3]) {
    let n = (2.0 * r).ceil() as usize + 4;
    let mut v = Volume::new([n, n, n], h, [0.0; 3]).unwrap();
    let c = [n as f64 * h / 2.0; 3];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                if (Vector3::from(v.voxel_centre([i, j, k])) - Vector3::from(c)).norm() <= r * h {
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    (v, c)
}

/// Every edge in exactly two triangles, used once in each direction (closed, oriented).
fn assert_closed_oriented(s: &TriSurface) {
    let mut e: HashMap<(usize, usize), i32> = HashMap::new();
    for t in &s.triangles {
        for k in 0..3 {
            *e.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &c) in &e {
        assert_eq!(c, 1, "directed edge ({a},{b}) used {c} times");
        assert_eq!(e.get(&(b, a)), Some(&1), "edge ({a},{b}) has no opposite");
    }
}

#[test]
fn marching_ball_is_closed_outward_and_round() {
    for sigma in [0.0, 1.0] {
        let (vol, c) = voxel_ball(8.0, 1e-4);
        let s = marching_surface(
            &vol,
            &MarchingParams {
                smoothing_sigma_voxels: sigma,
                ..Default::default()
            },
        )
        .unwrap();
        assert_closed_oriented(&s);
        let euler =
            s.vertices.len() as i64 - (3 * s.triangles.len() / 2) as i64 + s.triangles.len() as i64;
        assert_eq!(euler, 2, "sphere Euler characteristic");
        // Outward: every triangle normal points away from the centre.
        for t in &s.triangles {
            let n = s.face_normal_raw(t);
            assert!(
                Vector3::from(n).dot(&(Vector3::from(s.vertices[t[0]]) - Vector3::from(c))) > 0.0
            );
        }
        // Enclosed volume by the divergence theorem ≈ volume of the voxel ball.
        let vol_s: f64 = s
            .triangles
            .iter()
            .map(|t| {
                let [a, b, cc] =
                    t.map(|i| <[f64; 3]>::from(Vector3::from(s.vertices[i]) - Vector3::from(c)));
                Vector3::from(a).dot(&Vector3::from(b).cross(&Vector3::from(cc))) / 6.0
            })
            .sum();
        // Smoothing by σ moves the ½-level of a ball of radius R inwards by ≈ σ²/R
        // (voxel units), so the expected volume ratio is (1 − σ²/R²)³.
        let vox = vol.label_counts()[1] as f64 * 1e-12;
        let expect = (1.0 - sigma * sigma / 64.0f64).powi(3);
        assert!(
            (vol_s / vox / expect - 1.0).abs() < 0.02,
            "σ={sigma}: {vol_s:e} vs {vox:e}·{expect}"
        );
    }
}

#[test]
fn embedding_moves_vertices_with_affine_fields_exactly() {
    let (vol, _) = voxel_ball(5.0, 1e-4);
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    let emb = Embedding::new(&s.vertices, &vol, &mesh).unwrap();
    // u(x) = t + A x, reproduced exactly by the trilinear interpolation (also where it
    // extrapolates).
    let a = Matrix3::new(1e-2, 2e-3, -3e-3, 4e-3, -2e-2, 1e-3, 0.0, 5e-3, 3e-2);
    let t = [1e-4, -2e-4, 3e-5];
    let u: Vec<f64> = mesh
        .nodes
        .iter()
        .flat_map(|x| {
            let ax = <[f64; 3]>::from(a * Vector3::from(*x));
            [t[0] + ax[0], t[1] + ax[1], t[2] + ax[2]]
        })
        .collect();
    let moved = emb.deformed(&mesh, &u).unwrap();
    for (p, q) in s.vertices.iter().zip(&moved) {
        let ax = <[f64; 3]>::from(a * Vector3::from(*p));
        let want = [
            p[0] + t[0] + ax[0],
            p[1] + t[1] + ax[1],
            p[2] + t[2] + ax[2],
        ];
        assert!(
            (Vector3::from(*q) - Vector3::from(want)).norm() < 1e-15,
            "{q:?} vs {want:?}"
        );
    }
    for w in &emb.weights {
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}

/// `p + B g` equals interpolating the formed field `U = Φg` (an independent path:
/// [`Embedding::deformed`]), for a random Φ with more vertices than one block.
#[test]
fn embedded_basis_equals_interpolating_the_formed_field() {
    let (vol, _) = voxel_ball(8.0, 1e-4);
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    assert!(s.vertices.len() > 1024, "{} vertices", s.vertices.len());
    let emb = Embedding::new(&s.vertices, &vol, &mesh).unwrap();
    let (n, m) = (3 * mesh.nodes.len(), 7);
    let hash =
        |i: usize, j: usize| (((i * 7919 + j * 104_729) % 1000) as f64 / 1000.0 - 0.5) * 1e-4;
    let phi = faer::Mat::<f64>::from_fn(n, m, hash);
    let g = [0.3, -1.2, 0.0, 2.5, 0.7, -0.4, 1.1];
    let u: Vec<f64> = (0..n)
        .map(|i| (0..m).map(|k| phi[(i, k)] * g[k]).sum())
        .collect();
    let want = emb.deformed(&mesh, &u).unwrap();
    let basis = emb.basis(&mesh, phi.as_ref()).unwrap();
    let mut got = vec![[0.0; 3]; basis.len()];
    basis.positions_into(&g, &mut got);
    for (a, b) in got.iter().zip(&want) {
        assert!(
            (Vector3::from(*a) - Vector3::from(*b)).norm() < 1e-15,
            "{a:?} vs {b:?}"
        );
    }
    assert!(emb.basis(&mesh, phi.as_ref().subrows(0, n - 3)).is_err());
}

/// `positions_many` for several coefficient vectors at once equals interpolating each
/// formed field `U = Φg_t` (independent path), and does not depend on the thread count.
#[test]
fn position_sweep_equals_interpolating_each_formed_field_for_any_thread_count() {
    let (vol, _) = voxel_ball(8.0, 1e-4);
    let mesh = HexMesh::from_volume(&vol).unwrap();
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    assert!(s.vertices.len() > 2 * 512, "{} vertices", s.vertices.len());
    let emb = Embedding::new(&s.vertices, &vol, &mesh).unwrap();
    let (n, m, count) = (3 * mesh.nodes.len(), 7, 5);
    let hash =
        |i: usize, j: usize| (((i * 7919 + j * 104_729) % 1000) as f64 / 1000.0 - 0.5) * 1e-4;
    let phi = faer::Mat::<f64>::from_fn(n, m, hash);
    let g: Vec<f64> = (0..m * count)
        .map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.3)
        .collect();
    let basis = emb.basis(&mesh, phi.as_ref()).unwrap();
    let in_pool = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| basis.positions_many(&g, count).unwrap())
    };
    let (one, two) = (in_pool(1), in_pool(2));
    assert_eq!(one.count(), count);
    let (mut got, mut got2) = (Vec::new(), Vec::new());
    for t in 0..count {
        let gt = &g[t * m..(t + 1) * m];
        let u: Vec<f64> = (0..n)
            .map(|i| (0..m).map(|k| phi[(i, k)] * gt[k]).sum())
            .collect();
        let want = emb.deformed(&mesh, &u).unwrap();
        one.positions_into(t, &mut got);
        two.positions_into(t, &mut got2);
        assert_eq!(got, got2, "thread count changed column {t}");
        assert_eq!(got.len(), want.len());
        for (a, b) in got.iter().zip(&want) {
            assert!(
                (Vector3::from(*a) - Vector3::from(*b)).norm() < 1e-15,
                "{a:?} vs {b:?}"
            );
        }
    }
    assert!(basis.positions_many(&g[1..], count).is_err());
}

/// A horn-like shell in its canonical frame (front +x, up +z), wider at the base so
/// the centre of mass is low, opening towards +x.
fn shell_points() -> Vec<[f64; 3]> {
    let mut p = Vec::new();
    for iz in 0..60 {
        let z = iz as f64 * 0.02 / 59.0;
        let r = 0.006 * (1.0 - 0.8 * z / 0.02);
        let nphi = 10 + (30.0 * r / 0.006) as usize;
        for ip in 0..=nphi {
            let phi = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * ip as f64 / nphi as f64;
            p.push([-r * phi.cos(), 0.7 * r * phi.sin(), z]);
        }
    }
    p
}

#[test]
fn principal_alignment_sign_rules() {
    let base = shell_points();
    for (k, w) in [[0.3, -2.0, 0.7], [2.5, 0.1, -0.4], [-1.0, 1.0, 2.8]]
        .iter()
        .enumerate()
    {
        let r = Rotation3::new(Vector3::from(*w)).into_inner();
        let pts: Vec<[f64; 3]> = base
            .iter()
            .map(|x| {
                let y = <[f64; 3]>::from(r * Vector3::from(*x));
                [y[0] + 0.1, y[1] - 0.2, y[2] + 0.6]
            })
            .collect();
        let al = align_principal(&pts, &AlignParams::default()).unwrap();
        // The aligned axes are the canonical ones carried by r.
        for axis in 0..3 {
            let c = al.rotation.row(axis).transpose().dot(&r.column(axis));
            assert!(c > 0.95, "case {k} axis {axis}: cos = {c}");
        }
        assert!((al.rotation.determinant() - 1.0).abs() < 1e-12);
    }
}

/// A main column with an antitragus column beside it, on a common base (voxels of
/// 0.2 mm): base z < 2 mm, main up to 20 mm, antitragus up to 6 mm.
fn antitragus_volume(with_antitragus: bool) -> Volume {
    let h = 2e-4;
    let mut v = Volume::new([14, 34, 104], h, [0.0; 3]).unwrap();
    for k in 0..104 {
        for j in 0..34 {
            for i in 0..14 {
                let c = v.voxel_centre([i, j, k]);
                let (y, z) = (c[1], c[2]);
                let inx = (2..12).contains(&i);
                let base = z < 2e-3 && (2..32).contains(&j);
                let main = z < 20e-3 && (2..14).contains(&j);
                let anti = with_antitragus && z < 6e-3 && (24..32).contains(&j);
                if inx && (base || main || anti) {
                    let _ = y;
                    let idx = v.index(i, j, k);
                    v.labels[idx] = TISSUE;
                }
            }
        }
    }
    v
}

#[test]
fn plane_sweep_finds_antitragus_height() {
    let vol = antitragus_volume(true);
    let s = marching_surface(
        &vol,
        &MarchingParams {
            smoothing_sigma_voxels: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    // Start 8.05 mm below the tip so that no plane coincides with a surface height.
    let p = SweepParams {
        start_below_top_m: 8.05e-3,
        step_m: 2e-4,
    };
    let r = plane_sweep(&s, &p).unwrap();
    // The antitragus surface tops out half a voxel above its last voxel centre row:
    // voxel rows end at 6 mm, the marching surface at 6.0 mm - 0.1 mm + 0.1 mm = 6.0 mm.
    let top_anti = s
        .vertices
        .iter()
        .filter(|v| v[1] > 4.6e-3)
        .map(|v| v[2])
        .fold(f64::MIN, f64::max);
    assert!(
        r.z_two_pieces_m < top_anti && top_anti <= r.z_cut_m + 1e-12,
        "{r:?} top {top_anti}"
    );
    assert!((r.z_cut_m - r.z_two_pieces_m - p.step_m).abs() < 1e-15);
    eprintln!(
        "sweep: antitragus top {top_anti:.5} m, cut at {:.5} m after {} steps",
        r.z_cut_m, r.steps
    );
}

#[test]
fn plane_sweep_reports_the_bottom() {
    let vol = antitragus_volume(false);
    let s = marching_surface(&vol, &MarchingParams::default()).unwrap();
    let e = plane_sweep(&s, &SweepParams::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bottom of the ear") && e.contains("steps"),
        "{e}"
    );
}

#[test]
fn boundary_quads_of_a_voxel_block() {
    let mut v = Volume::new([3, 2, 1], 1.0, [0.0; 3]).unwrap();
    v.labels = vec![TISSUE; 6];
    let m = HexMesh::from_volume(&v).unwrap();
    let q = boundary_quads(&m);
    // Faces: 2 × (x·y + x·z + y·z) = 2 × (6 + 3 + 2).
    assert_eq!(q.len(), 22);
    let qs = boundary_triangles(&m, |_| true);
    // Closed, outward, area = box surface.
    assert_closed_oriented(&qs.surface);
    assert!((qs.surface.area() - 2.0 * (6.0 + 3.0 + 2.0)).abs() < 1e-12);
    let c = [1.5, 1.0, 0.5];
    for t in &qs.surface.triangles {
        let n = qs.surface.face_normal_raw(t);
        let cen = <[f64; 3]>::from(Vector3::from(qs.surface.vertices[t[0]]) - Vector3::from(c));
        assert!(Vector3::from(n).dot(&Vector3::from(cen)) > 0.0 && Vector3::from(n).norm() > 0.0);
    }
}
