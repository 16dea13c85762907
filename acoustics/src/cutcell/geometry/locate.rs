//! The cell, and piece of its air, that hold a point (the monopole's position).

use super::{CutGeometry, SOLID};
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;

impl CutGeometry {
    /// Number of pieces of the cell's air the monopole at x lies in, and its trilinear
    /// coordinates: `(special index, piece)` or `None` for a template cell; errors if x
    /// lies in the solid.
    pub fn locate(&self, grid: &Grid, x: [f64; 3]) -> Result<Option<(usize, usize)>> {
        let c = crate::source::check_monopole_cell(grid, x)?;
        self.locate_in_cell(grid, x, c)
    }

    /// As [`CutGeometry::locate`] with the cell given (x in or on it).
    pub fn locate_in_cell(
        &self,
        grid: &Grid,
        x: [f64; 3],
        c: [usize; 3],
    ) -> Result<Option<(usize, usize)>> {
        let ci = grid.cell_index(c[0], c[1], c[2]);
        let in_solid = || AcousticsError::SourceInTissue {
            x: x[0],
            y: x[1],
            z: x[2],
            cell: c,
        };
        if self.solid[ci] {
            return Err(in_solid());
        }
        let sp = self.special_of[ci];
        if sp == u32::MAX {
            return Ok(None);
        }
        let Ok(li) = self.labels.binary_search_by(|(cc, _)| cc.cmp(&ci)) else {
            return Ok(Some((sp as usize, 0)));
        };
        // the sub-cube and Kuhn tetrahedron that hold x
        let s = self.params.subdivisions;
        let p0 = grid.node_position(c[0], c[1], c[2]);
        let xi: [f64; 3] = std::array::from_fn(|a| ((x[a] - p0[a]) / grid.h).clamp(0.0, 1.0));
        let sc: [usize; 3] = std::array::from_fn(|a| ((xi[a] * s as f64) as usize).min(s - 1));
        let t: [f64; 3] = std::array::from_fn(|a| xi[a] * s as f64 - sc[a] as f64);
        let sub = |d: usize| {
            let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
            (sc[0] + dx) + (s + 1) * ((sc[1] + dy) + (s + 1) * (sc[2] + dz))
        };
        // Kuhn tetrahedron of axis order (a, b, c): t_a ≥ t_b ≥ t_c
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| t[b].total_cmp(&t[a]));
        let bit = [1usize, 2, 4];
        let verts = [0, bit[order[0]], bit[order[0]] + bit[order[1]], 7];
        let bary = [
            1.0 - t[order[0]],
            t[order[0]] - t[order[1]],
            t[order[1]] - t[order[2]],
            t[order[2]],
        ];
        let (labels, phi) = (&self.labels[li].1, &self.phi[li]);
        let value: f64 = (0..4).map(|v| bary[v] * phi[sub(verts[v])]).sum();
        if value <= 0.0 {
            return Err(in_solid());
        }
        let piece = verts
            .iter()
            .map(|&v| labels[sub(v)])
            .find(|&l| l != SOLID)
            .ok_or_else(in_solid)?;
        Ok(Some((sp as usize, piece as usize)))
    }
}
