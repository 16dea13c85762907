//! The landmark dots: dart throwing on the visible inner face, painting into the volume,
//! and moving a dot that would touch another or fall apart.

use super::{Dot, EarShape, PhantomError, PhantomParams};
use deform::volume::{Volume, LANDMARK, TISSUE};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The depth of every dot: three voxels, at most 0.6 of the wall (at least one voxel
/// where the wall allows).
fn dot_depth(p: &PhantomParams) -> f64 {
    let (h, wall) = (p.voxel_size_m, p.shape.wall_m);
    (3.0 * h).min(0.6 * wall).max(h.min(0.6 * wall))
}

/// One dart on the visible inner face: a dot at least `spacing` (surface points)
/// from every dot of `others`, or `None` after 20 000 misses.
fn draw_dot(p: &PhantomParams, rng: &mut ChaCha8Rng, others: &[Dot], spacing: f64) -> Option<Dot> {
    let s = &p.shape;
    let depth = dot_depth(p);
    let max_back = 70f64.to_radians();
    let z_low = 5.5e-3;
    for _ in 0..20_000 {
        let phi_b: f64 = rng.random_range(-max_back..max_back);
        let phi = phi_b + std::f64::consts::PI;
        let z_top = s.edge_height(phi) - 0.8e-3;
        let z: f64 = rng.random_range(0.0..1.0) * (s.length_m - z_low) + z_low;
        let diameter = rng.random_range(p.dot_diameter_m[0]..=p.dot_diameter_m[1]);
        if z > z_top {
            continue;
        }
        let surface = s.inner_point(phi, z);
        if others
            .iter()
            .any(|d| (Vector3::from(d.surface_m) - Vector3::from(surface)).norm() < spacing)
        {
            continue;
        }
        let normal = s.inner_normal(phi);
        let position = [0, 1, 2].map(|d| surface[d] - 0.5 * depth * normal[d]);
        return Some(Dot {
            phi_rad: phi,
            z_m: z,
            diameter_m: diameter,
            depth_m: depth,
            surface_m: surface,
            normal,
            position_m: position,
            voxels: 0,
            ct_id: usize::MAX,
        });
    }
    None
}

/// Places the dots by dart throwing on the visible inner face; returns them and the
/// spacing the last one was placed at (it shrinks by 10 % whenever the face is full).
fn place_dots(p: &PhantomParams, rng: &mut ChaCha8Rng) -> (Vec<Dot>, f64) {
    let mut dots: Vec<Dot> = Vec::new();
    let mut spacing = p.dot_spacing_m;
    while dots.len() < p.landmark_count {
        match draw_dot(p, rng, &dots, spacing) {
            Some(dot) => dots.push(dot),
            None => spacing *= 0.9, // the face is full at this spacing: pack closer
        }
    }
    (dots, spacing)
}

/// Seed offset of the stream that moves dots which would merge ([`paint_dots`]): a
/// stream of its own, so that phantoms that never move a dot keep every other draw.
const RELOCATION_STREAM: u64 = 0x6d6f_7665_646f_7473; // "movedots"

/// Places and paints the dots of `p` into `volume` (tissue only, as from
/// [`voxelise_shape`]), drawing from `rng`. Every dot ends up as exactly one
/// 26-connected component of [`LANDMARK`] voxels of its own: a dot whose voxels would
/// touch (26-neighbour) or overlap another dot's, or that would fall apart into
/// several components, is unpainted and moved to a new dart (drawn from a stream of its
/// own, seeded from `p.seed`, so phantoms that move no dot are unchanged). Returns the
/// dots and how many were moved.
pub fn paint_dots(
    p: &PhantomParams,
    volume: &mut Volume,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<Dot>, usize), PhantomError> {
    let (mut dots, mut spacing) = place_dots(p, rng);
    let mut relocate = ChaCha8Rng::seed_from_u64(p.seed ^ RELOCATION_STREAM);
    let mut moved = 0;
    let mut painted_voxels = Vec::new();
    for i in 0..dots.len() {
        let mut tries = 0;
        loop {
            paint_dot(volume, &p.shape, &mut dots[i], &mut painted_voxels);
            if is_isolated_component(volume, &painted_voxels) {
                break;
            }
            for &v in &painted_voxels {
                volume.labels[v] = TISSUE;
            }
            tries += 1;
            if tries > 1000 {
                return Err(PhantomError::Inconsistent(format!(
                    "dot {i} could not be placed apart from the others after 1000 tries \
                     (spacing {:.3} mm, voxel {:.3} mm)",
                    spacing * 1e3,
                    p.voxel_size_m * 1e3
                )));
            }
            let (before, after) = dots.split_at(i);
            let others: Vec<Dot> = before.iter().chain(&after[1..]).cloned().collect();
            let dot = loop {
                match draw_dot(p, &mut relocate, &others, spacing) {
                    Some(d) => break d,
                    None => spacing *= 0.9,
                }
            };
            dots[i] = dot;
            moved += 1;
        }
    }
    Ok((dots, moved))
}

/// Whether the voxels `own` (just painted, non-empty) form one 26-connected component
/// that no other [`LANDMARK`] voxel touches.
fn is_isolated_component(volume: &Volume, own: &[usize]) -> bool {
    if own.is_empty() {
        return false;
    }
    let mut sorted = own.to_vec();
    sorted.sort_unstable();
    let mine = |v: usize| sorted.binary_search(&v).is_ok();
    // Touching another dot?
    if own
        .iter()
        .flat_map(|&v| volume.neighbours26(v))
        .any(|w| volume.labels[w] == LANDMARK && !mine(w))
    {
        return false;
    }
    // One component? (flood fill within `own`)
    let mut seen = vec![false; sorted.len()];
    let mut stack = vec![0usize];
    seen[0] = true;
    let mut reached = 1;
    while let Some(a) = stack.pop() {
        for w in volume.neighbours26(sorted[a]) {
            if let Ok(b) = sorted.binary_search(&w) {
                if !seen[b] {
                    seen[b] = true;
                    reached += 1;
                    stack.push(b);
                }
            }
        }
    }
    reached == sorted.len()
}

/// Paints one dot into the volume: tissue voxels whose centre lies within the dot's
/// disc (tangential distance ≤ d/2 on the inner face) and within `depth` of the inner
/// surface. Where that catches no voxel (coarse grids), the tissue voxel nearest to the
/// painted position is painted, so every dot leaves a mark. The voxels it turned from
/// tissue into landmark go to `painted` (cleared first); voxels already painted by
/// another dot are left to that dot (and make this one touch it).
fn paint_dot(volume: &mut Volume, shape: &EarShape, dot: &mut Dot, painted: &mut Vec<usize>) {
    painted.clear();
    let h = volume.voxel_size_m;
    let reach = 0.5 * dot.diameter_m + dot.depth_m + 2.0 * h;
    let slope = (1.0 + shape.cone_slope * shape.cone_slope).sqrt();
    let lo = [0, 1, 2].map(|d| {
        (((dot.surface_m[d] - reach - volume.origin_m[d]) / h)
            .floor()
            .max(0.0)) as usize
    });
    let hi = [0, 1, 2].map(|d| {
        ((((dot.surface_m[d] + reach - volume.origin_m[d]) / h).ceil()) as usize)
            .min(volume.dims[d] - 1)
    });
    let r_c = shape.inner_radius(dot.z_m);
    let mut nearest: Option<(f64, usize)> = None;
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                let idx = volume.index(i, j, k);
                if volume.labels[idx] != TISSUE {
                    continue;
                }
                let q = volume.voxel_centre([i, j, k]);
                let d_nom = (Vector3::from(q) - Vector3::from(dot.position_m)).norm();
                if nearest.is_none_or(|(b, _)| d_nom < b) {
                    nearest = Some((d_nom, idx));
                }
                let rho = (q[0] * q[0] + q[1] * q[1]).sqrt();
                let depth_in = (rho - shape.inner_radius(q[2])) / slope;
                if !(0.0..=dot.depth_m).contains(&depth_in) {
                    continue;
                }
                let mut dphi = q[1].atan2(q[0]) - dot.phi_rad;
                dphi = (dphi + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                let tangential = ((r_c * dphi).powi(2) + ((q[2] - dot.z_m) * slope).powi(2)).sqrt();
                if tangential <= 0.5 * dot.diameter_m {
                    volume.labels[idx] = LANDMARK;
                    painted.push(idx);
                }
            }
        }
    }
    if painted.is_empty() {
        if let Some((_, idx)) = nearest {
            volume.labels[idx] = LANDMARK;
            painted.push(idx);
        }
    }
    dot.voxels = painted.len();
}
