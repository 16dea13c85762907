//! Node copies (no leak through thin walls): each node gets one unknown per air
//! component of its support, and the special cells are those assembled from pieces.
//!
//! The Q1 basis function of a node is restricted to the air of its support (the 8 cells
//! around it). Where that air has several components — the two sides of a wall thinner
//! than two cells — the node gets one copy per component, each a separate unknown whose
//! basis function lives on its own component only (the doubling of cut finite elements,
//! e.g. Hansbo & Hansbo 2004). Pieces of neighbouring cells belong to the same component
//! when they share a positive sub-node on the faces between them. The copy with the
//! largest air volume is the node's *primary* unknown, stored on the lattice; the others
//! are extra unknowns after the lattice.
//!
//! Cells whose matrices are not the standard template — the cut cells, and air cells
//! next to a node with more than one copy — are *special*: each of their pieces carries
//! its moments and the unknown of each of its 8 corners.

use rayon::prelude::*;

use super::super::quadrature::{add_box_moments, Moments, MOMENTS};
use super::union_find::UnionFind;
use super::{CutGeometry, Piece, SpecialCell, SOLID};
use crate::grid::Grid;

impl CutGeometry {
    /// Gives every node its copies, marks the special cells and numbers the extra copies.
    pub(super) fn number_copies(
        &mut self,
        grid: &Grid,
        cut_index: &[u32],
        cut_pieces: Vec<Vec<(Moments, f64, [f64; 3])>>,
    ) {
        let s = self.params.subdivisions;
        let double = self.params.double_nodes;
        let n = grid.n;
        let m = grid.nodes();
        let nn = grid.node_count();
        // nodes of cut cells
        let mut touched: Vec<usize> = Vec::new();
        for (c, _) in &self.labels {
            let idx = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
            for d in 0..8 {
                let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                touched.push((idx[0] + dx) + m[0] * ((idx[1] + dy) + m[1] * (idx[2] + dz)));
            }
        }
        touched.sort_unstable();
        touched.dedup();
        // copies of each touched node: (cell, piece) → copy, copy 0 the primary
        let piece_count = |cell: usize| -> usize {
            if self.solid[cell] {
                0
            } else if cut_index[cell] != u32::MAX {
                cut_pieces[cut_index[cell] as usize].len()
            } else {
                1
            }
        };
        let volume = |cell: usize, piece: usize| -> f64 {
            if cut_index[cell] != u32::MAX {
                cut_pieces[cut_index[cell] as usize][piece].1
            } else {
                1.0
            }
        };
        let label_at = |cell: usize, sub: [usize; 3]| -> u8 {
            if self.solid[cell] {
                SOLID
            } else if cut_index[cell] != u32::MAX {
                let l = &self.labels[cut_index[cell] as usize].1;
                l[sub[0] + (s + 1) * (sub[1] + (s + 1) * sub[2])]
            } else {
                0
            }
        };
        let copies: Vec<Vec<(usize, u8, u8)>> = touched
            .par_iter()
            .map(|&node| {
                let ni = [node % m[0], (node / m[0]) % m[1], node / (m[0] * m[1])];
                // the 8 cells around the node (None outside the grid)
                let cells: [Option<usize>; 8] = std::array::from_fn(|d| {
                    let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                    let ci = [ni[0] + dx, ni[1] + dy, ni[2] + dz];
                    if (0..3).any(|a| ci[a] == 0 || ci[a] > n[a]) {
                        None
                    } else {
                        Some((ci[0] - 1) + n[0] * ((ci[1] - 1) + n[1] * (ci[2] - 1)))
                    }
                });
                let mut base = [0usize; 9];
                for d in 0..8 {
                    base[d + 1] = base[d] + cells[d].map_or(0, piece_count);
                }
                let mut uf = UnionFind::new(base[8]);
                // block sub-nodes on the three planes through the node
                for c in 0..=2 * s {
                    for b in 0..=2 * s {
                        for a in 0..=2 * s {
                            if a != s && b != s && c != s {
                                continue;
                            }
                            let mut first: Option<usize> = None;
                            let opts = |v: usize| -> &'static [usize] {
                                if v < s {
                                    &[0]
                                } else if v > s {
                                    &[1]
                                } else {
                                    &[0, 1]
                                }
                            };
                            for &dz in opts(c) {
                                for &dy in opts(b) {
                                    for &dx in opts(a) {
                                        let d = dx + 2 * dy + 4 * dz;
                                        let Some(cell) = cells[d] else { continue };
                                        let sub = [a - dx * s, b - dy * s, c - dz * s];
                                        let l = label_at(cell, sub);
                                        if l == SOLID {
                                            continue;
                                        }
                                        let id = base[d] + l as usize;
                                        match first {
                                            None => first = Some(id),
                                            Some(f) => uf.union(f, id),
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                // components, ordered by decreasing air volume (ties: lowest member)
                let mut comps: Vec<(usize, f64)> = Vec::new();
                let mut root_of = vec![0usize; base[8]];
                for d in 0..8 {
                    for p in 0..(base[d + 1] - base[d]) {
                        let id = base[d] + p;
                        let r = uf.find(id);
                        root_of[id] = r;
                        let v = volume(cells[d].unwrap(), p);
                        match comps.iter_mut().find(|(rr, _)| *rr == r) {
                            Some(e) => e.1 += v,
                            None => comps.push((r, v)),
                        }
                    }
                }
                comps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                let mut out = Vec::new();
                for d in 0..8 {
                    for p in 0..(base[d + 1] - base[d]) {
                        let r = root_of[base[d] + p];
                        let copy = if double {
                            comps.iter().position(|(rr, _)| *rr == r).unwrap()
                        } else {
                            0
                        };
                        out.push((cells[d].unwrap(), p as u8, copy as u8));
                    }
                }
                out
            })
            .collect();
        // extra unknowns, numbered by node then copy
        let mut extra_base = vec![usize::MAX; touched.len()];
        for (t, list) in copies.iter().enumerate() {
            let nc = list.iter().map(|e| e.2 as usize + 1).max().unwrap_or(0);
            if nc > 1 {
                extra_base[t] = self.extra_node.len();
                for _ in 1..nc {
                    self.extra_node.push(touched[t]);
                }
            }
        }
        // special cells: cut cells, and air cells next to a doubled node
        let mut special_cells: Vec<usize> = self.labels.iter().map(|(c, _)| *c).collect();
        for (t, list) in copies.iter().enumerate() {
            if extra_base[t] != usize::MAX {
                special_cells.extend(list.iter().map(|e| e.0));
            }
        }
        special_cells.sort_unstable();
        special_cells.dedup();
        let dof = |cell: usize, piece: usize, corner: usize| -> usize {
            let idx = [cell % n[0], (cell / n[0]) % n[1], cell / (n[0] * n[1])];
            let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, corner >> 2);
            let node = (idx[0] + dx) + m[0] * ((idx[1] + dy) + m[1] * (idx[2] + dz));
            let Ok(t) = touched.binary_search(&node) else {
                return node;
            };
            if extra_base[t] == usize::MAX {
                return node;
            }
            let copy = copies[t]
                .iter()
                .find(|e| e.0 == cell && e.1 as usize == piece)
                .map_or(0, |e| e.2 as usize);
            if copy == 0 {
                node
            } else {
                nn + extra_base[t] + copy - 1
            }
        };
        let mut full = [0.0; MOMENTS];
        add_box_moments(&mut full, [0.0; 3], 1.0);
        self.specials = special_cells
            .iter()
            .map(|&cell| {
                let idx = [cell % n[0], (cell / n[0]) % n[1], cell / (n[0] * n[1])];
                let p0 = grid.node_position(idx[0], idx[1], idx[2]);
                let pieces: Vec<(Moments, f64, [f64; 3])> = if cut_index[cell] != u32::MAX {
                    cut_pieces[cut_index[cell] as usize].clone()
                } else {
                    vec![(full, 1.0, [0.5; 3])]
                };
                SpecialCell {
                    cell,
                    pieces: pieces
                        .into_iter()
                        .enumerate()
                        .map(|(p, (moments, air_fraction, r))| Piece {
                            moments,
                            air_fraction,
                            point: std::array::from_fn(|a| p0[a] + grid.h * r[a]),
                            dofs: std::array::from_fn(|d| dof(cell, p, d)),
                        })
                        .collect(),
                }
            })
            .collect();
        for (i, sc) in self.specials.iter().enumerate() {
            self.special_of[sc.cell] = i as u32;
        }
        // primaries: nodes with air in their support, not on a Dirichlet face
        let mut probe = grid.clone();
        probe.tissue.copy_from_slice(&self.solid);
        self.active = probe.active_nodes();
    }
}
