//! The air sealed off from the outer air: unknowns in a closed rigid pocket are removed.

use super::union_find::UnionFind;
use super::CutGeometry;
use crate::grid::Grid;

impl CutGeometry {
    /// Deactivates every unknown whose air is not connected to the outer air (the
    /// component of the lowest active node, next to the grid's boundary).
    pub(super) fn remove_closed_air(&mut self, grid: &Grid) {
        let nl = grid.node_count();
        let ne = self.extra_node.len();
        self.extra_active = vec![true; ne];
        let n = grid.n;
        let m = grid.nodes();
        let mut uf = UnionFind::new(nl + ne);
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = i + n[0] * (j + n[1] * k);
                    if self.solid[c] || self.special_of[c] != u32::MAX {
                        continue;
                    }
                    let first = i + m[0] * (j + m[1] * k);
                    for d in 1..8 {
                        let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                        uf.union(first, (i + dx) + m[0] * ((j + dy) + m[1] * (k + dz)));
                    }
                }
            }
        }
        for sc in &self.specials {
            for p in &sc.pieces {
                for d in 1..8 {
                    uf.union(p.dofs[0], p.dofs[d]);
                }
            }
        }
        let Some(outer) = self.active.iter().position(|&a| a) else {
            return;
        };
        let outer = uf.find(outer);
        let mut removed = 0;
        for d in 0..nl + ne {
            if self.dof_active(nl, d) && uf.find(d) != outer {
                removed += 1;
                if d < nl {
                    self.active[d] = false;
                } else {
                    self.extra_active[d - nl] = false;
                }
            }
        }
        self.closed_air_unknowns = removed;
    }
}
