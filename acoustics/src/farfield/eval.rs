//! Evaluation of u∞ in given directions from the kept quadrature data.
//!
//! Evaluation. The points lie on a lattice (cell corner + Gauss offset per axis), so the
//! plane wave factors, `w(y) = Π_a e^{−ik x̂_a y_a}`: [`FarField::eval`] takes the three
//! factors from per-axis tables (one pass over the points per direction),
//! [`FarField::eval_many`] also shares the sum along one axis between the directions
//! with the same component along it (the rows of an azimuth/elevation grid share
//! sin(elevation)) and sums the remaining plane for a chunk of directions as one matrix
//! product (see `Lines`). Both reorder the sum of [`FarField::eval_direct`], nothing else.

use num_complex::Complex64;
use rayon::prelude::*;

use super::lines::Lines;
use super::FarField;

impl FarField {
    /// The plane waves of direction x̂ to sum: x̂ itself and, with a baffle, its image
    /// R x̂ with the phase shift of `w₂` (`(direction, k·shift)` pairs).
    fn waves(&self, xhat: [f64; 3]) -> ([([f64; 3], f64); 2], usize) {
        let mut w = [(xhat, 0.0), (xhat, 0.0)];
        let mut n = 1;
        if let Some((a, p)) = self.mirror {
            // w₂(y) = e^{−ik x̂·y*}, y* = y − 2(y_a − p)e_a ⇒ x̂·y* = (Rx̂)·y + 2 p x̂_a
            let mut r = xhat;
            r[a] = -r[a];
            w[1] = (r, self.k * (2.0 * p * xhat[a]));
            n = 2;
        }
        (w, n)
    }

    /// `Σ_q e^{−ik d·y_q} (−ik u_q d·∇χ_q − ∇u_q·∇χ_q) w_q`, times `e^{−i shift}`, with
    /// the plane wave factored per axis on the lattice.
    fn wave_sum(&self, d: [f64; 3], shift: f64) -> Complex64 {
        let k = self.k;
        let ik = Complex64::new(0.0, k);
        let phase0 = Complex64::from_polar(1.0, -shift);
        // separable plane wave: e^{−ik x̂·y} = Π_a e^{−ik x̂_a y_a} on the lattice
        let tables: [Vec<Complex64>; 3] = [0, 1, 2].map(|a| {
            self.lattice_coords[a]
                .iter()
                .map(|&y| Complex64::from_polar(1.0, -k * d[a] * y))
                .collect()
        });
        let parts: Vec<Complex64> = self
            .lattice
            .par_chunks(8192)
            .enumerate()
            .map(|(ci, idx)| {
                let base = ci * 8192;
                let mut acc = Complex64::new(0.0, 0.0);
                for (l, li) in idx.iter().enumerate() {
                    let q = base + l;
                    let w = tables[0][li[0] as usize]
                        * tables[1][li[1] as usize]
                        * tables[2][li[2] as usize];
                    let gc = self.wgrad_chi[q];
                    let dg = d[0] * gc[0] + d[1] * gc[1] + d[2] * gc[2];
                    // (u ∇w − w ∇u)·∇χ = w (−ik u x̂·∇χ − ∇u·∇χ)
                    acc += w * (-ik * self.u[q] * dg - self.wgrad_u_chi[q]);
                }
                acc
            })
            .collect();
        phase0 * parts.iter().sum::<Complex64>()
    }

    /// u∞ in direction x̂ (unit vector): one pass over the points, the plane wave from
    /// per-axis tables. For many directions [`FarField::eval_many`] is faster.
    pub fn eval(&self, xhat: [f64; 3]) -> Complex64 {
        let (waves, n) = self.waves(xhat);
        let mut total = Complex64::new(0.0, 0.0);
        for &(d, shift) in &waves[..n] {
            total += self.wave_sum(d, shift);
        }
        -total / (4.0 * std::f64::consts::PI)
    }

    /// u∞ for many directions (unit vectors), the same values as [`FarField::eval`] up to
    /// rounding. Directions that share a component (an azimuth/elevation grid shares
    /// sin(elevation) along each row) are evaluated together by the separable sum of
    /// [`Lines`]; a list without such sharing falls back to one [`FarField::eval`] each.
    /// The result does not depend on the number of threads.
    pub fn eval_many(&self, dirs: &[[f64; 3]]) -> Vec<Complex64> {
        let mut waves = Vec::with_capacity(2 * dirs.len());
        let mut per_dir = 1;
        for &d in dirs {
            let (w, n) = self.waves(d);
            waves.extend_from_slice(&w[..n]);
            per_dir = n;
        }
        let sums = match Lines::plan(self, &waves) {
            Some(lines) => lines.wave_sums(self, &waves),
            None => waves.iter().map(|&(d, s)| self.wave_sum(d, s)).collect(),
        };
        sums.chunks(per_dir.max(1))
            .map(|s| {
                let mut total = Complex64::new(0.0, 0.0);
                for v in s {
                    total += v;
                }
                -total / (4.0 * std::f64::consts::PI)
            })
            .collect()
    }

    /// u∞ by direct evaluation of e^{−ik x̂·y} at every point (reference for `eval`).
    pub fn eval_direct(&self, xhat: [f64; 3]) -> Complex64 {
        let k = self.k;
        let ik = Complex64::new(0.0, k);
        let mut dirs = vec![(xhat, 0.0)];
        if let Some((a, p)) = self.mirror {
            let mut r = xhat;
            r[a] = -r[a];
            dirs.push((r, 2.0 * p * xhat[a]));
        }
        let mut total = Complex64::new(0.0, 0.0);
        for (d, ph0) in &dirs {
            for (q, y) in self.points.iter().enumerate() {
                let w = Complex64::from_polar(
                    1.0,
                    -k * (d[0] * y[0] + d[1] * y[1] + d[2] * y[2] + ph0),
                );
                let gc = self.wgrad_chi[q];
                let dg = d[0] * gc[0] + d[1] * gc[1] + d[2] * gc[2];
                total += w * (-ik * self.u[q] * dg - self.wgrad_u_chi[q]);
            }
        }
        -total / (4.0 * std::f64::consts::PI)
    }
}
