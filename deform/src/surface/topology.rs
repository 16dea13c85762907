//! Whether a smooth surface has the topology of the voxel model it was drawn from.
//!
//! The marching surface is the iso-surface ½ of the voxel indicator blurred with a
//! Gaussian of σ voxels ([`super::marching`]). Blurring thins walls: the centre of a slab
//! w voxels thick keeps a value above ½ only if erf(w / (2√2 σ)) > ½, i.e. w > 1.35 σ.
//! With σ = 1 the one-voxel walls of a thin pinna open into holes — handles of the
//! surface that sound passes through and that a lattice resolves or not depending on its
//! offset — so the acoustic boundary needs a surface whose topology is checked.
//!
//! The check compares Euler characteristics. A closed triangle surface has
//! χ = V − E + F = 2(components − handles). The boundary of the voxel solid (the union of
//! its closed unit cubes) has twice the χ of the solid, and the solid's χ is the
//! alternating count V − E + F − C of the cubical complex of those cubes.

use super::TriSurface;
use crate::volume::Volume;

/// χ = V − E + F of a closed triangle surface (vertices shared by index).
pub fn surface_euler(surf: &TriSurface) -> i64 {
    let mut edges: Vec<(usize, usize)> = surf
        .triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])].map(|(a, b)| (a.min(b), a.max(b))))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    let mut used = vec![false; surf.vertices.len()];
    for t in &surf.triangles {
        for &v in t {
            used[v] = true;
        }
    }
    let v = used.iter().filter(|&&u| u).count() as i64;
    v - edges.len() as i64 + surf.triangles.len() as i64
}

/// χ of the boundary of the solid voxels of `volume`: 2 (V − E + F − C) of the cubical
/// complex of their closed cubes. Cells of the complex live on the doubled lattice
/// (2i + d, d ∈ {0, 1, 2}); a cell's dimension is its number of odd coordinates.
pub fn voxel_boundary_euler(volume: &Volume) -> i64 {
    let n = volume.dims;
    let m = [2 * n[0] + 1, 2 * n[1] + 1, 2 * n[2] + 1];
    let mut present = vec![false; m[0] * m[1] * m[2]];
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                if !Volume::is_solid_label(volume.label(i, j, k)) {
                    continue;
                }
                for c in 0..3 {
                    for b in 0..3 {
                        for a in 0..3 {
                            present[(2 * i + a) + m[0] * ((2 * j + b) + m[1] * (2 * k + c))] = true;
                        }
                    }
                }
            }
        }
    }
    let mut chi = 0i64;
    for (idx, _) in present.iter().enumerate().filter(|(_, &p)| p) {
        let (x, y, z) = (idx % m[0], (idx / m[0]) % m[1], idx / (m[0] * m[1]));
        let dim = (x % 2) + (y % 2) + (z % 2);
        chi += if dim % 2 == 0 { 1 } else { -1 };
    }
    2 * chi
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::surface::{marching_surface, MarchingParams};
    use crate::volume::TISSUE;

    fn set(vol: &mut Volume, i: usize, j: usize, k: usize) {
        let v = vol.index(i, j, k);
        vol.labels[v] = TISSUE;
    }

    /// Hand-counted complexes: one cube (sphere, χ = 2), a ring of 8 cubes around a
    /// hole (torus, χ = 0), two cubes meeting along an edge only (one solid, χ = 2).
    #[test]
    fn voxel_euler_of_known_solids() {
        let mut one = Volume::new([3, 3, 3], 1e-3, [0.0; 3]).unwrap();
        set(&mut one, 1, 1, 1);
        assert_eq!(voxel_boundary_euler(&one), 2);
        let mut ring = Volume::new([3, 3, 1], 1e-3, [0.0; 3]).unwrap();
        for j in 0..3 {
            for i in 0..3 {
                if (i, j) != (1, 1) {
                    set(&mut ring, i, j, 0);
                }
            }
        }
        assert_eq!(voxel_boundary_euler(&ring), 0);
        let mut diag = Volume::new([2, 2, 1], 1e-3, [0.0; 3]).unwrap();
        set(&mut diag, 0, 0, 0);
        set(&mut diag, 1, 1, 0);
        assert_eq!(voxel_boundary_euler(&diag), 2);
    }

    /// A hollow cube whose faces are one-voxel panels in a two-voxel frame (the thin
    /// wall of an ear between thicker folds), 16³ voxels of `h` metres.
    pub(crate) fn panel_cube(h: f64) -> Volume {
        let n = 16;
        let mut cube = Volume::new([n; 3], h, [0.0; 3]).unwrap();
        let face = |x: usize| x == 2 || x == 13;
        let rim = |x: usize| (2..=3).contains(&x) || (12..=13).contains(&x);
        for k in 2..14 {
            for j in 2..14 {
                for i in 2..14 {
                    let panel = face(i) || face(j) || face(k);
                    let frame = [i, j, k].iter().filter(|&&x| rim(x)).count() >= 2;
                    if panel || frame {
                        set(&mut cube, i, j, k);
                    }
                }
            }
        }
        cube
    }

    /// σ = 1 opens the panels of [`panel_cube`] (the surface's χ differs from the voxel
    /// model's), σ = ½ keeps them (χ = 4: the outer and the inner sphere of a hollow
    /// ball).
    #[test]
    fn blur_opens_one_voxel_walls_and_the_check_sees_it() {
        let cube = panel_cube(1e-4);
        assert_eq!(voxel_boundary_euler(&cube), 4);
        let chi = |sigma: f64| {
            let params = MarchingParams {
                smoothing_sigma_voxels: sigma,
                ..MarchingParams::default()
            };
            surface_euler(&marching_surface(&cube, &params).unwrap())
        };
        assert_ne!(chi(1.0), 4, "σ = 1 should open the one-voxel panels");
        assert_eq!(chi(0.5), 4);
    }
}
