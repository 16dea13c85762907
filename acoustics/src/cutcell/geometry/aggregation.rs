//! Small unknowns (aggregation): an unknown whose pieces all hold little air is the
//! linear extrapolation of two unknowns of a well-filled neighbouring cell.

use super::CutGeometry;
use crate::grid::Grid;

impl CutGeometry {
    /// The constraint of unknown d, if it has small support.
    pub fn constraint(&self, d: usize) -> Option<&[(usize, f64); 2]> {
        self.constraints
            .binary_search_by(|(c, _)| c.cmp(&d))
            .ok()
            .map(|i| &self.constraints[i].1)
    }

    /// Finds the unknowns whose pieces are all small (air fraction < η) and that touch no
    /// template air cell, constrains each to the linear extrapolation along a grid line
    /// from the best-filled piece of a face neighbour (outside its support) that shares an
    /// unknown with one of its pieces, and deactivates it. Q1's linear functions stay in
    /// the space (the aggregated unfitted FEM of Badia, Verdugo & Martín 2018, reduced to
    /// one extrapolation line).
    pub(super) fn constrain_small(&mut self, grid: &Grid) {
        let eta = self.params.small_piece;
        if eta <= 0.0 {
            return;
        }
        let nl = grid.node_count();
        let n = grid.n;
        let m = grid.nodes();
        let mut best: std::collections::HashMap<usize, (f64, usize, usize)> =
            std::collections::HashMap::new();
        for (si, sc) in self.specials.iter().enumerate() {
            for (pi, p) in sc.pieces.iter().enumerate() {
                for &d in &p.dofs {
                    let e = best.entry(d).or_insert((-1.0, si, pi));
                    if p.air_fraction > e.0 {
                        *e = (p.air_fraction, si, pi);
                    }
                }
            }
        }
        let mut bad: Vec<(usize, usize, usize)> = best
            .iter()
            .filter(|(&d, &(f, _, _))| f < eta && self.dof_active(nl, d))
            .map(|(&d, &(_, si, pi))| (d, si, pi))
            .collect();
        bad.sort_unstable();
        let cell_ijk = |c: usize| [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
        let node_idx = |i: [usize; 3]| i[0] + m[0] * (i[1] + m[1] * i[2]);
        // the 8 unknowns of a non-solid cell's pieces: (air fraction, dofs)
        let pieces_of = |c: usize| -> Vec<(f64, [usize; 8])> {
            if self.solid[c] {
                return Vec::new();
            }
            match self.special_of[c] {
                u32::MAX => {
                    let ci = cell_ijk(c);
                    vec![(
                        1.0,
                        std::array::from_fn(|d| {
                            node_idx([ci[0] + (d & 1), ci[1] + ((d >> 1) & 1), ci[2] + (d >> 2)])
                        }),
                    )]
                }
                sp => self.specials[sp as usize]
                    .pieces
                    .iter()
                    .map(|p| (p.air_fraction, p.dofs))
                    .collect(),
            }
        };
        let mut out = Vec::new();
        for (d, si, pi) in bad {
            // touches a template air cell? then it is not small
            let node = if d < nl { d } else { self.extra_node[d - nl] };
            if d < nl {
                let ni = [node % m[0], (node / m[0]) % m[1], node / (m[0] * m[1])];
                let mut template = false;
                for c in 0..8 {
                    let ci: [i64; 3] =
                        std::array::from_fn(|a| ni[a] as i64 - 1 + ((c >> a) & 1) as i64);
                    if (0..3).any(|a| ci[a] < 0 || ci[a] >= n[a] as i64) {
                        continue;
                    }
                    let cc = ci[0] as usize + n[0] * (ci[1] as usize + n[1] * ci[2] as usize);
                    if !self.solid[cc] && self.special_of[cc] == u32::MAX {
                        template = true;
                    }
                }
                if template {
                    continue;
                }
            }
            let cell = self.specials[si].cell;
            let piece = &self.specials[si].pieces[pi];
            let Some(corner) = piece.dofs.iter().position(|&x| x == d) else {
                continue;
            };
            let ci = cell_ijk(cell);
            let mut choice: Option<(f64, [(usize, f64); 2])> = None;
            for a in 0..3 {
                let b = (corner >> a) & 1;
                // the neighbour across the face of `cell` away from the node
                let nb = ci[a] as i64 + if b == 0 { 1 } else { -1 };
                if nb < 0 || nb >= n[a] as i64 {
                    continue;
                }
                let mut cj = ci;
                cj[a] = nb as usize;
                let c2 = cj[0] + n[0] * (cj[1] + n[1] * cj[2]);
                for (f2, dofs2) in pieces_of(c2) {
                    if f2 < eta {
                        continue;
                    }
                    // shared face corners: in `cell` bit a = 1 − b, in the neighbour bit a = b
                    let shares = (0..8).filter(|q| (q >> a) & 1 == 1 - b).any(|q| {
                        let q2 = (q & !(1 << a)) | (b << a);
                        piece.dofs[q] == dofs2[q2]
                    });
                    if !shares {
                        continue;
                    }
                    // r₀: the node next to d along a (on the shared face), r₁ the one after
                    let q0 = (corner & !(1 << a)) | (b << a);
                    let q1 = (corner & !(1 << a)) | ((1 - b) << a);
                    let (r0, r1) = (dofs2[q0], dofs2[q1]);
                    if !self.dof_active(nl, r0) || !self.dof_active(nl, r1) {
                        continue;
                    }
                    if choice.as_ref().is_none_or(|c| f2 > c.0) {
                        choice = Some((f2, [(r0, 2.0), (r1, -1.0)]));
                    }
                }
            }
            if let Some((_, w)) = choice {
                out.push((d, w));
            }
        }
        for &(d, _) in &out {
            if d < nl {
                self.active[d] = false;
            } else {
                self.extra_active[d - nl] = false;
            }
        }
        self.constraints = out;
    }
}
