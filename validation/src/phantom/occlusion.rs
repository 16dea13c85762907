//! Occlusion: an occupancy bitmap of the deformed tissue, and whether a line of sight
//! crosses it.

/// Occupancy bitmap of deformed tissue on a grid of cell `h` (for occlusion tests).
pub(super) struct Occupancy {
    origin: [f64; 3],
    h: f64,
    dims: [usize; 3],
    bits: Vec<bool>,
}

impl Occupancy {
    pub(super) fn new(points: &[[f64; 3]], h: f64) -> Occupancy {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in points {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let origin = lo.map(|v| v - 2.0 * h);
        let dims = [0, 1, 2].map(|d| ((hi[d] - origin[d]) / h).ceil() as usize + 3);
        let mut occ = Occupancy {
            origin,
            h,
            dims,
            bits: vec![false; dims[0] * dims[1] * dims[2]],
        };
        for p in points {
            if let Some(i) = occ.cell(*p) {
                occ.bits[i] = true;
            }
        }
        occ
    }

    fn cell(&self, p: [f64; 3]) -> Option<usize> {
        let mut c = [0usize; 3];
        for d in 0..3 {
            let f = ((p[d] - self.origin[d]) / self.h).floor();
            if f < 0.0 || f >= self.dims[d] as f64 {
                return None;
            }
            c[d] = f as usize;
        }
        Some(c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2]))
    }

    /// Whether the segment from `start` in direction `dir` (unit) over `length` meets
    /// tissue, marching in steps of h/2.
    pub(super) fn blocked(&self, start: [f64; 3], dir: [f64; 3], length: f64) -> bool {
        let steps = (length / (0.5 * self.h)).ceil() as usize;
        (0..=steps).any(|i| {
            let t = i as f64 * 0.5 * self.h;
            let p = [0, 1, 2].map(|d| start[d] + t * dir[d]);
            self.cell(p).is_some_and(|c| self.bits[c])
        })
    }
}
