//! The boundary of an open surface: its odd edges, grouped into holes, and a report of
//! where they are.

use super::TriangleMesh;
use std::collections::HashMap;

impl TriangleMesh {
    /// Edges used by an odd number of triangles (the boundary of an open surface),
    /// sorted; empty for a closed surface.
    pub fn odd_edges(&self) -> Vec<[usize; 2]> {
        let mut count: HashMap<[usize; 2], usize> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry([a.min(b), a.max(b)]).or_default() += 1;
            }
        }
        let mut odd: Vec<[usize; 2]> = count
            .into_iter()
            .filter(|(_, c)| c % 2 == 1)
            .map(|(e, _)| e)
            .collect();
        odd.sort_unstable();
        odd
    }

    /// The holes of an open surface: the odd edges ([`Self::odd_edges`]) grouped into
    /// connected boundary loops, largest first; empty for a closed surface.
    pub fn holes(&self) -> Vec<Hole> {
        let odd = self.odd_edges();
        // Union–find over the boundary vertices.
        let mut parent: HashMap<usize, usize> = HashMap::new();
        fn find(p: &mut HashMap<usize, usize>, v: usize) -> usize {
            let mut r = v;
            while let Some(&q) = p.get(&r) {
                if q == r {
                    break;
                }
                r = q;
            }
            p.insert(v, r);
            r
        }
        for &[a, b] in &odd {
            parent.entry(a).or_insert(a);
            parent.entry(b).or_insert(b);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent.insert(ra, rb);
            }
        }
        let mut groups: HashMap<usize, (usize, Vec<usize>)> = HashMap::new();
        for &[a, b] in &odd {
            let r = find(&mut parent, a);
            let g = groups.entry(r).or_default();
            g.0 += 1;
            g.1.extend([a, b]);
        }
        let mut holes: Vec<Hole> = groups
            .into_values()
            .map(|(edges, mut vs)| {
                vs.sort_unstable();
                vs.dedup();
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                let mut c = [0.0; 3];
                for &v in &vs {
                    for d in 0..3 {
                        lo[d] = lo[d].min(self.vertices[v][d]);
                        hi[d] = hi[d].max(self.vertices[v][d]);
                        c[d] += self.vertices[v][d] / vs.len() as f64;
                    }
                }
                Hole {
                    edges,
                    centre_m: c,
                    lo_m: lo,
                    hi_m: hi,
                }
            })
            .collect();
        holes.sort_by(|a, b| {
            b.edges
                .cmp(&a.edges)
                .then(a.centre_m[0].total_cmp(&b.centre_m[0]))
        });
        holes
    }

    /// `None` for a closed surface, else a sentence saying where its holes are
    /// (millimetres), for error messages.
    pub fn open_surface_report(&self) -> Option<String> {
        let holes = self.holes();
        if holes.is_empty() {
            return None;
        }
        Some(open_surface_message(&holes))
    }
}

/// The sentence of [`TriangleMesh::open_surface_report`] for the holes `holes` (at
/// least one; the three largest are listed, millimetres).
pub fn open_surface_message(holes: &[Hole]) -> String {
    {
        let mm = |v: [f64; 3]| format!("({:.3}, {:.3}, {:.3})", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3);
        let list: Vec<String> = holes
            .iter()
            .take(3)
            .map(|h| {
                format!(
                    "{} boundary edges around {} mm, spanning {}–{} mm",
                    h.edges,
                    mm(h.centre_m),
                    mm(h.lo_m),
                    mm(h.hi_m)
                )
            })
            .collect();
        let more = if holes.len() > 3 {
            format!(" and {} more", holes.len() - 3)
        } else {
            String::new()
        };
        format!(
            "the surface is open: {} hole(s) (edges used by an odd number of triangles): {}{more}; close it (e.g. fill holes in MeshLab or Blender) first",
            holes.len(),
            list.join("; ")
        )
    }
}

/// One hole of an open surface: a connected set of boundary edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Hole {
    /// Boundary edges in it.
    pub edges: usize,
    /// Mean of its vertices, metres.
    pub centre_m: [f64; 3],
    /// Its axis-aligned box, metres.
    pub lo_m: [f64; 3],
    /// Its axis-aligned box, metres.
    pub hi_m: [f64; 3],
}
