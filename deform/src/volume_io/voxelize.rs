//! Voxelisation of a closed triangle surface by the winding number along rays.
//!
//! For each voxel column (fixed y, z at voxel centres) a ray is cast along +x. Every
//! triangle whose (y, z) projection covers the ray contributes a crossing at its
//! x, with sign +1 or −1 from the x-component of its normal. The winding number of a
//! voxel centre is the sum of the signs of the crossings beyond it; the voxel is
//! solid when it is non-zero (the non-zero rule: it is independent of the surface's
//! orientation and counts nested or overlapping shells sensibly).
//!
//! **Robustness.** A ray through a shared edge or vertex must be counted once. The 2-D
//! edge functions are computed from each edge's endpoints in a canonical order (lower
//! vertex index first), so two triangles sharing an edge see exactly opposite values;
//! a ray exactly on an edge (value 0) is assigned by a fixed tie-break on the edge's
//! direction (a symbolic perturbation), so exactly one of the two triangles takes it.
//! Triangles seen edge-on (zero projected area) cover nothing. Pinched vertices
//! (non-manifold points, as in the shared bat-head mesh) do not matter: only edges
//! need to be matched. A surface with an edge used an odd number of times is open
//! and refused before voxelising.

use super::triangles::TriangleMesh;
use crate::error::{DeformError, Result};
use crate::volume::{Volume, TISSUE};
use rayon::prelude::*;

/// Edge function orient(a, b, p) in the (y, z) plane with a canonical endpoint order,
/// perturbed so that it is never zero: returns a value whose *sign* is that of the
/// exact orientation with the tie-break.
#[inline]
fn edge_sign(verts: &[[f64; 3]], a: usize, b: usize, p: [f64; 2]) -> f64 {
    let (lo, hi, flip) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
    let (u, v) = (verts[lo], verts[hi]);
    let w = (v[1] - u[1]) * (p[1] - u[2]) - (v[2] - u[2]) * (p[0] - u[1]);
    let w = if w != 0.0 {
        w
    } else {
        // Tie-break: as if p moved by an infinitesimal (ε, ε²) in (y, z).
        let dy = v[1] - u[1];
        let dz = v[2] - u[2];
        let t = -dz + 0.0 * dy; // ∂w/∂p_y = −dz … first order in ε
        if t != 0.0 {
            t
        } else {
            dy // second order: ∂w/∂p_z = dy
        }
    };
    flip * w
}

/// Voxelises `mesh` on a grid of voxel edge `h` covering its bounding box plus one
/// voxel of air on every side.
pub fn voxelize(mesh: &TriangleMesh, h: f64) -> Result<Volume> {
    voxelize_with_budget(mesh, h, crate::limits::MemoryBudget::default())
}

/// [`voxelize`] refusing a grid whose labels and column bins would exceed `budget`.
pub fn voxelize_with_budget(
    mesh: &TriangleMesh,
    h: f64,
    budget: crate::limits::MemoryBudget,
) -> Result<Volume> {
    let holes = mesh.holes();
    if !holes.is_empty() {
        return Err(DeformError::OpenSurface { holes });
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(DeformError::OutOfRange {
            what: "voxel size (m)",
            value: h,
            expected: "a positive length",
        });
    }
    let (lo, hi) = mesh.bounding_box();
    // The grid size in floating point first: a far vertex (or a tiny voxel) must give
    // an error, never a wrapped usize.
    let cells = [0, 1, 2].map(|d| ((hi[d] - lo[d]) / h).ceil() + 2.0);
    let voxels: f64 = cells.iter().product();
    // One label byte per voxel (filled in place) plus a triangle bin (24 bytes) per
    // (y, z) column.
    let bytes = voxels + 24.0 * cells[1] * cells[2];
    if !(cells.iter().all(|c| c.is_finite()) && voxels <= 4e9 && bytes <= budget.bytes as f64) {
        let extent: Vec<f64> = (0..3).map(|d| hi[d] - lo[d]).collect();
        return Err(DeformError::OverBudget {
            what: "voxel grid too large (more than 4e9 voxels or the memory budget); check the \
                   voxel size and the mesh unit",
            needed_bytes: bytes,
            budget_bytes: budget.bytes as f64,
            measured: vec![
                ("voxels along x", cells[0]),
                ("voxels along y", cells[1]),
                ("voxels along z", cells[2]),
                ("voxels", voxels),
                ("extent x (m)", extent[0]),
                ("extent y (m)", extent[1]),
                ("extent z (m)", extent[2]),
                ("voxel size (m)", h),
            ],
        });
    }
    let dims = cells.map(|c| c as usize);
    let origin = [0, 1, 2].map(|d| lo[d] - h);
    let mut volume = Volume::new(dims, h, origin)?;
    let [nx, ny, nz] = dims;
    let v = &mesh.vertices;
    // Bin triangles by the columns (j, k) their projection's bounding box covers.
    let col_of =
        |y: f64, z: f64| -> (f64, f64) { ((y - origin[1]) / h - 0.5, (z - origin[2]) / h - 0.5) };
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); ny * nz];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let (mut jy0, mut jy1, mut kz0, mut kz1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &i in tri {
            let (cy, cz) = col_of(v[i][1], v[i][2]);
            jy0 = jy0.min(cy);
            jy1 = jy1.max(cy);
            kz0 = kz0.min(cz);
            kz1 = kz1.max(cz);
        }
        let (j0, j1) = (
            jy0.ceil().max(0.0) as usize,
            (jy1.floor().min(ny as f64 - 1.0)) as i64,
        );
        let (k0, k1) = (
            kz0.ceil().max(0.0) as usize,
            (kz1.floor().min(nz as f64 - 1.0)) as i64,
        );
        for k in k0 as i64..=k1 {
            for j in j0 as i64..=j1 {
                bins[j as usize + ny * k as usize].push(t as u32);
            }
        }
    }
    // Each z slab of the labels is filled in place (no second copy of the grid).
    volume
        .labels
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slab)| {
            let bins = &bins;
            let mut crossings: Vec<(f64, i32)> = Vec::new();
            for j in 0..ny {
                let p = [
                    origin[1] + (j as f64 + 0.5) * h,
                    origin[2] + (k as f64 + 0.5) * h,
                ];
                crossings.clear();
                for &t in &bins[j + ny * k] {
                    let [a, b, c] = mesh.triangles[t as usize];
                    let wa = edge_sign(v, b, c, p);
                    let wb = edge_sign(v, c, a, p);
                    let wc = edge_sign(v, a, b, p);
                    let inside_pos = wa > 0.0 && wb > 0.0 && wc > 0.0;
                    let inside_neg = wa < 0.0 && wb < 0.0 && wc < 0.0;
                    if !(inside_pos || inside_neg) {
                        continue;
                    }
                    // Barycentric x of the crossing (use exact-sign edge values; the
                    // perturbed zeros contribute weight ~0 anyway).
                    let (sa, sb, sc) = (wa.abs(), wb.abs(), wc.abs());
                    let s = sa + sb + sc;
                    let x = (sa * v[a][0] + sb * v[b][0] + sc * v[c][0]) / s;
                    crossings.push((x, if inside_pos { 1 } else { -1 }));
                }
                if crossings.is_empty() {
                    continue;
                }
                crossings.sort_by(|a, b| a.0.total_cmp(&b.0));
                // Winding of a point = −(sum of signs of crossings before it) up to a
                // global sign; far left (x → −∞) the winding is 0.
                let mut next = 0;
                let mut winding = 0i32;
                for i in 0..nx {
                    let x = origin[0] + (i as f64 + 0.5) * h;
                    while next < crossings.len() && crossings[next].0 < x {
                        winding += crossings[next].1;
                        next += 1;
                    }
                    if winding != 0 {
                        slab[i + nx * j] = TISSUE;
                    }
                }
            }
        });
    if volume.label_counts()[1] == 0 {
        return Err(DeformError::NoSolution {
            what: "the surface encloses no voxel centre (too small for this grid?)",
            searched: vec![("voxel size (m)", h)],
        });
    }
    Ok(volume)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned box surface (12 triangles, outward oriented).
    fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> TriangleMesh {
        let mut vertices = Vec::new();
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..2 {
                    vertices.push([[lo[0], hi[0]][i], [lo[1], hi[1]][j], [lo[2], hi[2]][k]]);
                }
            }
        }
        let quads = crate::mesh_boundary::BOX_CORNER_FACES;
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriangleMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn box_aligned_with_voxel_faces_is_exact() {
        // Box corners on voxel faces: every ray runs through shared edges of the
        // diagonal splits; the count must still be exact.
        let m = cuboid([0.0, 0.0, 0.0], [1.0, 0.5, 0.75]);
        let v = voxelize(&m, 0.125).unwrap();
        assert_eq!(v.label_counts()[1], 8 * 4 * 6);
        assert!((m.enclosed_volume() - 0.375).abs() < 1e-15);
    }

    #[test]
    fn rays_through_vertices_and_edges_count_once() {
        // Box whose faces pass exactly through voxel centres (rays hit edges and
        // vertices of the triangulation).
        let m = cuboid([0.05, 0.05, 0.05], [0.95, 0.45, 0.65]);
        let v = voxelize(&m, 0.1).unwrap();
        // Centres strictly inside plus, with the tie-break, one of the two boundary
        // layers per axis: the count lies between the open and the closed box.
        let n = v.label_counts()[1];
        assert!((8 * 3 * 5..=10 * 5 * 7).contains(&n), "{n}");
        // No column is left half-filled (parity errors would leave stray voxels):
        // every solid voxel lies within the box's closed extent.
        for idx in 0..v.len() {
            if v.labels[idx] != 0 {
                let c = v.voxel_centre(v.ijk(idx));
                assert!(
                    c[0] > 0.0
                        && c[0] < 1.0
                        && c[1] > 0.0
                        && c[1] < 0.5
                        && c[2] > 0.0
                        && c[2] < 0.7,
                    "{c:?}"
                );
            }
        }
    }

    #[test]
    fn open_surface_is_refused() {
        let mut m = cuboid([0.0; 3], [1.0; 3]);
        m.triangles.pop();
        let err = voxelize(&m, 0.1).unwrap_err().to_string();
        assert!(err.contains("open"), "{err}");
    }
}
