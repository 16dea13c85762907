//! Assembly of the cut-cell system: the lattice stencil of the primaries and the
//! triplets of the entries that involve an extra copy.
//!
//! Template cells (air, away from cut cells and doubled nodes) use the lattice stencil of
//! [`crate::stencil`]. A piece P of a special cell adds
//!
//! ```text
//!   A_P = h Σ_a Λ_a K_a(P) − k² S h³ (M(P) + f_P (M_α − M₀)),
//! ```
//!
//! K_a, M the exact reference matrices of P's moments ([`super::quadrature::piece_matrices`]),
//! f_P its air fraction, M_α − M₀ the mass-blending correction of a full cell
//! ([`crate::stencil`], "Mass blending"), scaled by the air the piece holds. Entries
//! between two primary unknowns go into the lattice stencil; entries that involve an
//! extra copy go into a sparse matrix E beside it: `A = [A_ll A_le; A_el A_ee]`.

use num_complex::Complex64;

use super::super::geometry::CutGeometry;
use super::super::quadrature::piece_matrices;
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;
use crate::stencil::{cell_coeffs, mass_blend_correction, Stencil};

/// Matrix entries (row, column, value) outside the lattice stencil.
pub type Triplets = Vec<(usize, usize, Complex64)>;

/// Lattice node of an unknown (a copy's node for an extra copy).
pub(super) fn node_of(geo: &CutGeometry, nl: usize, d: usize) -> usize {
    if d < nl {
        d
    } else {
        geo.extra_node[d - nl]
    }
}

/// The active unknowns that unknown d stands for, with weights: itself, the two of its
/// constraint ([`CutGeometry::constraints`]), or none (inactive).
pub fn expand(geo: &CutGeometry, nl: usize, d: usize) -> Vec<(usize, f64)> {
    if let Some(c) = geo.constraint(d) {
        c.to_vec()
    } else if geo.dof_active(nl, d) && geo.active[node_of(geo, nl, d)] {
        vec![(d, 1.0)]
    } else {
        Vec::new()
    }
}

/// Assembles the system at wavenumber k with the mass term × `shift`: the lattice stencil
/// and the triplets that involve extra copies; with `fold`, every copy is its node
/// (the folded operator of the coarse levels) and there are no triplets.
pub fn assemble(
    grid: &Grid,
    geo: &CutGeometry,
    k: f64,
    shift: Complex64,
    blend: f64,
    fold: bool,
) -> Result<(Stencil, Triplets)> {
    let nl = grid.node_count();
    let mut template = grid.clone();
    for c in 0..template.tissue.len() {
        template.tissue[c] = geo.solid[c] || geo.special_of[c] != u32::MAX;
    }
    let mut st = Stencil::assemble_with_active(&template, k, shift, geo.active.clone(), blend);
    drop(template);
    let h = grid.h;
    let corr = mass_blend_correction(blend);
    let m = grid.nodes();
    let n = grid.n;
    let mut trip = Vec::new();
    for sc in &geo.specials {
        let idx = [
            sc.cell % n[0],
            (sc.cell / n[0]) % n[1],
            sc.cell / (n[0] * n[1]),
        ];
        if (0..3).any(|a| grid.sigma_cell_mean(a, idx[a]) != 0.0) {
            return Err(AcousticsError::Mesh(format!(
                "cut cell {idx:?} lies in the PML: the surface must stay in the physical region"
            )));
        }
        let cc = cell_coeffs(grid, idx, k, shift);
        for piece in &sc.pieces {
            let t = piece_matrices(&piece.moments);
            let terms: [Vec<(usize, f64)>; 8] =
                std::array::from_fn(|p| expand(geo, nl, piece.dofs[p]));
            for p in 0..8 {
                for q in 0..8 {
                    let a = cc.lambda[0] * (h * t[0][p][q])
                        + cc.lambda[1] * (h * t[1][p][q])
                        + cc.lambda[2] * (h * t[2][p][q])
                        - cc.mass * (h * h * h * (t[3][p][q] + piece.air_fraction * corr[p][q]));
                    for &(dp, wp) in &terms[p] {
                        let np = node_of(geo, nl, dp);
                        for &(dq, wq) in &terms[q] {
                            let nq = node_of(geo, nl, dq);
                            let v = a * (wp * wq);
                            let pi = [np % m[0], (np / m[0]) % m[1], np / (m[0] * m[1])];
                            let qi = [nq % m[0], (nq / m[0]) % m[1], nq / (m[0] * m[1])];
                            let o: [isize; 3] =
                                std::array::from_fn(|a| qi[a] as isize - pi[a] as isize);
                            let near = o.iter().all(|v| v.abs() <= 1);
                            if near && (fold || (dp < nl && dq < nl)) {
                                let slot = ((o[0] + 1) + 3 * (o[1] + 1) + 9 * (o[2] + 1)) as usize;
                                st.st[27 * np + slot] += v;
                            } else if !fold {
                                trip.push((dp, dq, v));
                            }
                            // folded: couplings beyond the 27-point stencil (from a
                            // constraint's extrapolation) are left out of the coarse levels
                        }
                    }
                }
            }
        }
    }
    Ok((st, trip))
}
