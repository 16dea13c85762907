//! Where a surface crosses itself: pairs of triangles, sharing no vertex, whose interiors
//! intersect along a segment of positive length (two overlapping shells, a fold, a wall
//! pushed through another). Touching (a vertex or an edge on another triangle) and
//! coplanar overlaps are not counted.
//!
//! Candidate pairs come from a uniform grid of cells twice the mean edge long: each
//! triangle is listed in every cell its bounding box meets, and a pair is tested only in
//! the cell holding the low corner of the two boxes' intersection, so each pair is tested
//! once. The test (after Möller 1997): each triangle's segment in the other's plane, and
//! the overlap of the two segments on the planes' common line.

use super::TriangleMesh;
use nalgebra::Vector3;
use rayon::prelude::*;
use std::collections::HashMap;

/// A triangle whose box covers more cells than this is tested against the others
/// directly (by box overlap) instead of being listed in every cell.
const MAX_CELLS_PER_TRIANGLE: i64 = 4096;
/// At most this many such large triangles are tested (each costs a pass over all
/// triangles); the rest are counted as not checked.
const MAX_LARGE_TRIANGLES: usize = 2000;

/// What [`TriangleMesh::self_crossings`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Crossings {
    /// Number of crossing pairs.
    pub total: usize,
    /// The first crossings, in increasing order of the pair.
    pub first: Vec<Crossing>,
    /// Large triangles (see the module doc) that were not tested.
    pub unchecked: usize,
}

/// One crossing: the two triangles and the middle of their common segment, metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Crossing {
    pub triangles: [usize; 2],
    pub at_m: [f64; 3],
}

type V = Vector3<f64>;

/// The segment of triangle `t` in the plane (unit normal `n`, offset `c`), if its
/// vertices lie strictly on both sides (beyond `eps`) or one lies on the plane between
/// the other two: `None` when the triangle only touches or misses the plane.
fn segment_in_plane(t: [V; 3], n: V, c: f64, eps: f64) -> Option<[V; 2]> {
    let d = t.map(|p| {
        let s = n.dot(&p) - c;
        if s.abs() <= eps {
            0.0
        } else {
            s
        }
    });
    if d.iter().all(|&s| s >= 0.0) || d.iter().all(|&s| s <= 0.0) {
        return None;
    }
    let mut pts = Vec::with_capacity(3);
    for k in 0..3 {
        let (i, j) = (k, (k + 1) % 3);
        if d[i] == 0.0 {
            pts.push(t[i]);
        } else if d[i] * d[j] < 0.0 {
            let s = d[i] / (d[i] - d[j]);
            pts.push(t[i] + s * (t[j] - t[i]));
        }
    }
    (pts.len() >= 2).then(|| [pts[0], pts[1]])
}

/// Where triangles `a` and `b` cross (see the module doc), with `eps` the length below
/// which distances count as zero.
fn crossing(a: [V; 3], b: [V; 3], eps: f64) -> Option<V> {
    let na = (a[1] - a[0]).cross(&(a[2] - a[0]));
    let nb = (b[1] - b[0]).cross(&(b[2] - b[0]));
    let (la, lb) = (na.norm(), nb.norm());
    if !(la > 0.0 && lb > 0.0) {
        return None; // a degenerate triangle bounds nothing
    }
    let (na, nb) = (na / la, nb / lb);
    let sa = segment_in_plane(a, nb, nb.dot(&b[0]), eps)?;
    let sb = segment_in_plane(b, na, na.dot(&a[0]), eps)?;
    let dir = na.cross(&nb);
    let ld = dir.norm();
    if ld <= 1e-12 {
        return None; // (nearly) coplanar: not counted
    }
    let dir = dir / ld;
    let interval = |s: [V; 2]| {
        let (p, q) = (dir.dot(&s[0]), dir.dot(&s[1]));
        (p.min(q), p.max(q))
    };
    let ((a0, a1), (b0, b1)) = (interval(sa), interval(sb));
    let (lo, hi) = (a0.max(b0), a1.min(b1));
    if hi - lo <= eps {
        return None;
    }
    // The middle of the overlap, on segment `sa` (which lies on the common line).
    let t_mid = 0.5 * (lo + hi);
    let (p, q) = (dir.dot(&sa[0]), dir.dot(&sa[1]));
    let s = if (q - p).abs() > 0.0 {
        (t_mid - p) / (q - p)
    } else {
        0.0
    };
    Some(sa[0] + s * (sa[1] - sa[0]))
}

impl TriangleMesh {
    /// Pairs of triangles that cross each other (see the module doc), in increasing
    /// order of the pair; at most `max` are returned, with the total count.
    pub fn self_crossings(&self, max: usize) -> Crossings {
        let none = Crossings {
            total: 0,
            first: Vec::new(),
            unchecked: 0,
        };
        let n = self.triangles.len();
        if n < 2 {
            return none;
        }
        let tri = |t: usize| self.triangles[t].map(|v| V::from(self.vertices[v]));
        let mut edge_sum = 0.0;
        for t in 0..n {
            let p = tri(t);
            edge_sum += (p[1] - p[0]).norm() + (p[2] - p[1]).norm() + (p[0] - p[2]).norm();
        }
        let (lo, hi) = self.bounding_box();
        let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        if !(size.is_finite() && size > 0.0) {
            return none;
        }
        let eps = 1e-9 * size;
        // Cells of twice the mean edge, but at most 512 per axis.
        let cell = (2.0 * edge_sum / (3 * n) as f64).max(size / 512.0);
        let index = |x: f64, a: usize| (((x - lo[a]) / cell).floor().max(0.0)) as i64;
        let boxes: Vec<([f64; 3], [f64; 3])> = (0..n)
            .map(|t| {
                let p = tri(t);
                (
                    [0, 1, 2].map(|a| p[0][a].min(p[1][a]).min(p[2][a])),
                    [0, 1, 2].map(|a| p[0][a].max(p[1][a]).max(p[2][a])),
                )
            })
            .collect();
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut large: Vec<usize> = Vec::new();
        for (t, (bl, bh)) in boxes.iter().enumerate() {
            let l = [0, 1, 2].map(|a| index(bl[a], a));
            let h = [0, 1, 2].map(|a| index(bh[a], a));
            if (0..3).map(|a| h[a] - l[a] + 1).product::<i64>() > MAX_CELLS_PER_TRIANGLE {
                large.push(t);
                continue;
            }
            for i in l[0]..=h[0] {
                for j in l[1]..=h[1] {
                    for k in l[2]..=h[2] {
                        cells.entry([i, j, k]).or_default().push(t as u32);
                    }
                }
            }
        }
        // Candidates: no shared vertex (neighbours meet there) and overlapping boxes.
        let candidates = |a: usize, b: usize| {
            let (ta, tb) = (self.triangles[a], self.triangles[b]);
            let (ba, bb) = (boxes[a], boxes[b]);
            !ta.iter().any(|v| tb.contains(v))
                && (0..3).all(|d| ba.0[d] <= bb.1[d] && bb.0[d] <= ba.1[d])
        };
        let test = |a: usize, b: usize| {
            crossing(tri(a), tri(b), eps).map(|at_m| Crossing {
                triangles: [a.min(b), a.max(b)],
                at_m: at_m.into(),
            })
        };
        let cells: Vec<([i64; 3], Vec<u32>)> = cells.into_iter().collect();
        // In parallel over cells; sorted after, so the result does not depend on threads.
        let mut found: Vec<Crossing> = cells
            .par_iter()
            .flat_map_iter(|(key, list)| {
                let mut here = Vec::new();
                // A cell lists its triangles in increasing order, so a < b.
                for (x, &a) in list.iter().enumerate() {
                    for &b in &list[x + 1..] {
                        let (a, b) = (a as usize, b as usize);
                        if !candidates(a, b) {
                            continue;
                        }
                        // Test the pair once: in the cell of the boxes' common low corner.
                        let low = [0, 1, 2].map(|d| index(boxes[a].0[d].max(boxes[b].0[d]), d));
                        if low == *key {
                            here.extend(test(a, b));
                        }
                    }
                }
                here
            })
            .collect();
        // Large triangles against every other triangle; a pair of two large ones from
        // the smaller index only, so every pair is tested once.
        let unchecked = large.len().saturating_sub(MAX_LARGE_TRIANGLES);
        let is_large: std::collections::HashSet<usize> = large.iter().copied().collect();
        let (is_large, candidates, test) = (&is_large, &candidates, &test);
        found.par_extend(
            large[..large.len() - unchecked]
                .par_iter()
                .flat_map_iter(|&a| {
                    (0..n)
                        .filter(move |&b| b != a && !(is_large.contains(&b) && b < a))
                        .filter(move |&b| candidates(a, b))
                        .filter_map(move |b| test(a, b))
                }),
        );
        found.sort_by_key(|c| c.triangles);
        Crossings {
            total: found.len(),
            first: found.into_iter().take(max).collect(),
            unchecked,
        }
    }

    /// A sentence saying where the surface crosses itself, or `None` when it does not.
    pub fn self_crossing_report(&self) -> Option<String> {
        let Crossings {
            total,
            first,
            unchecked,
        } = self.self_crossings(3);
        let note = if unchecked > 0 {
            format!(" ({unchecked} very large triangles were not checked)")
        } else {
            String::new()
        };
        if total == 0 {
            return (unchecked > 0)
                .then(|| format!("the surface was checked for self-crossings only in part{note}"));
        }
        let at: Vec<String> = first
            .iter()
            .map(|c| {
                let p = c.at_m.map(|v| v * 1e3);
                format!(
                    "triangles {} and {} at ({:.3}, {:.3}, {:.3}) mm",
                    c.triangles[0], c.triangles[1], p[0], p[1], p[2]
                )
            })
            .collect();
        Some(format!(
            "the surface crosses itself: {total} pair(s) of triangles intersect, e.g. {}{note}",
            at.join("; ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type P = [f64; 3];

    /// An axis-aligned box surface, outward quads split in two.
    fn cuboid(lo: P, hi: P, offset: usize) -> (Vec<P>, Vec<[usize; 3]>) {
        let v: Vec<P> = (0..8)
            .map(|c| {
                [
                    [lo[0], hi[0]][c & 1],
                    [lo[1], hi[1]][(c >> 1) & 1],
                    [lo[2], hi[2]][c >> 2],
                ]
            })
            .collect();
        let mut t = Vec::new();
        for q in crate::mesh_boundary::BOX_CORNER_FACES {
            t.push([q[0] + offset, q[1] + offset, q[2] + offset]);
            t.push([q[0] + offset, q[2] + offset, q[3] + offset]);
        }
        (v, t)
    }

    fn mesh(parts: &[(P, P)]) -> TriangleMesh {
        let mut m = TriangleMesh::default();
        for &(lo, hi) in parts {
            let (v, t) = cuboid(lo, hi, m.vertices.len());
            m.vertices.extend(v);
            m.triangles.extend(t);
        }
        m
    }

    /// Every pair by brute force, for comparison with the grid.
    fn brute(m: &TriangleMesh) -> Vec<[usize; 2]> {
        let size = {
            let (lo, hi) = m.bounding_box();
            (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max)
        };
        let tri = |t: usize| m.triangles[t].map(|v| V::from(m.vertices[v]));
        let mut out = Vec::new();
        for a in 0..m.triangles.len() {
            for b in a + 1..m.triangles.len() {
                if m.triangles[a].iter().any(|v| m.triangles[b].contains(v)) {
                    continue;
                }
                if crossing(tri(a), tri(b), 1e-9 * size).is_some() {
                    out.push([a, b]);
                }
            }
        }
        out
    }

    #[test]
    fn a_box_does_not_cross_itself_and_two_overlapping_boxes_do() {
        let one = mesh(&[([0.0; 3], [1.0, 2.0, 3.0])]);
        assert_eq!(one.self_crossings(10).total, 0);
        assert!(one.self_crossing_report().is_none());
        // Two boxes overlapping in [0.5, 1] × [0.5, 2] × [0.5, 3]: their faces cross
        // along the overlap's edges.
        let two = mesh(&[([0.0; 3], [1.0, 2.0, 3.0]), ([0.5; 3], [1.5, 2.5, 3.5])]);
        let Crossings {
            total: n,
            first: found,
            ..
        } = two.self_crossings(usize::MAX);
        let pairs: Vec<[usize; 2]> = found.iter().map(|c| c.triangles).collect();
        assert_eq!(pairs, brute(&two));
        assert!(n > 0);
        // Every crossing point lies on both boxes' surfaces.
        let on_surface = |p: P, lo: P, hi: P| {
            (0..3).all(|a| p[a] >= lo[a] - 1e-12 && p[a] <= hi[a] + 1e-12)
                && (0..3).any(|a| (p[a] - lo[a]).abs() < 1e-12 || (p[a] - hi[a]).abs() < 1e-12)
        };
        for c in &found {
            assert!(on_surface(c.at_m, [0.0; 3], [1.0, 2.0, 3.0]), "{c:?}");
            assert!(on_surface(c.at_m, [0.5; 3], [1.5, 2.5, 3.5]), "{c:?}");
        }
        let r = two.self_crossing_report().unwrap();
        assert!(
            r.contains("crosses itself") && r.contains(&format!("{n} pair")),
            "{r}"
        );
    }

    #[test]
    fn touching_boxes_and_a_box_inside_a_box_do_not_cross() {
        // Face to face (the second box starts where the first ends), and nested.
        let touching = mesh(&[([0.0; 3], [1.0; 3]), ([1.0, 0.0, 0.0], [2.0, 1.0, 1.0])]);
        assert_eq!(touching.self_crossings(10).total, 0);
        let nested = mesh(&[([0.0; 3], [3.0; 3]), ([1.0; 3], [2.0; 3])]);
        assert_eq!(nested.self_crossings(10).total, 0);
    }

    #[test]
    fn a_corner_pushed_through_the_opposite_face_is_found_there() {
        let mut m = mesh(&[([0.0; 3], [1.0; 3])]);
        // Corner 0 (at the origin) pushed through the far face x = 1, near (1.2, 0.3, 0.3).
        m.vertices[0] = [1.2, 0.3, 0.3];
        let Crossings {
            total: n,
            first: found,
            ..
        } = m.self_crossings(usize::MAX);
        assert!(n > 0);
        let pairs: Vec<[usize; 2]> = found.iter().map(|c| c.triangles).collect();
        assert_eq!(pairs, brute(&m));
        assert!(
            found.iter().all(|c| (c.at_m[0] - 1.0).abs() < 0.25),
            "{found:?}"
        );
    }

    /// A triangle larger than the cell budget (a slanted plane through a grid of small
    /// boxes) is tested directly, and finds what brute force finds.
    #[test]
    fn a_very_large_triangle_is_tested_against_all_others() {
        let boxes: Vec<(P, P)> = (0..4096)
            .map(|i| {
                let (x, y, z) = ((i % 16) as f64, ((i / 16) % 16) as f64, (i / 256) as f64);
                ([x, y, z], [x + 0.2, y + 0.2, z + 0.2])
            })
            .collect();
        let mut m = mesh(&boxes);
        let k = m.vertices.len();
        m.vertices
            .extend([[-0.1, -0.1, 15.4], [15.6, -0.1, 0.1], [-0.1, 15.6, 0.1]]);
        m.triangles.push([k, k + 1, k + 2]);
        // The plane triangle's box covers more cells than the budget (cells of twice the
        // mean edge, as in `self_crossings`), so it takes the direct path.
        let edges: f64 = m
            .triangles
            .iter()
            .map(|t| {
                let p = t.map(|v| V::from(m.vertices[v]));
                (p[1] - p[0]).norm() + (p[2] - p[1]).norm() + (p[0] - p[2]).norm()
            })
            .sum();
        let cell = 2.0 * edges / (3 * m.triangles.len()) as f64;
        assert!((15.7 / cell).powi(3) > 2.0 * MAX_CELLS_PER_TRIANGLE as f64);
        let c = m.self_crossings(usize::MAX);
        assert_eq!(c.unchecked, 0);
        assert!(c.total > 0);
        let last = m.triangles.len() - 1;
        assert!(c.first.iter().all(|x| x.triangles[1] == last));
        // Brute force over the large triangle's pairs (the boxes do not cross).
        let size = 15.7;
        let tri = |t: usize| m.triangles[t].map(|v| V::from(m.vertices[v]));
        let want: Vec<[usize; 2]> = (0..last)
            .filter(|&a| crossing(tri(a), tri(last), 1e-9 * size).is_some())
            .map(|a| [a, last])
            .collect();
        let got: Vec<[usize; 2]> = c.first.iter().map(|x| x.triangles).collect();
        assert_eq!(got, want);
    }
}
