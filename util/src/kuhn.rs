//! The Kuhn (Freudenthal) split of a cube into six tetrahedra.
//!
//! Corners are numbered by their bit code `x + 2y + 4z` (each of x, y, z is 0 or 1).
//! Each tetrahedron walks from corner 0 to corner 7 along the cube's edges in one of the
//! six axis orders (p, q, r): `0 → e_p → e_p + e_q → 7`. All six share the main diagonal,
//! and the same split in every cube of a lattice makes a piecewise-linear interpolant of
//! corner values continuous across cube faces (the split of each face is the same seen
//! from its two cubes).

/// The six tetrahedra, as corner bit codes, in the axis orders (0,1), (0,2), (1,0),
/// (1,2), (2,0), (2,1) of their first two steps.
pub const KUHN: [[usize; 4]; 6] = {
    const ORDERS: [[usize; 2]; 6] = [[0, 1], [0, 2], [1, 0], [1, 2], [2, 0], [2, 1]];
    let mut out = [[0; 4]; 6];
    let mut t = 0;
    while t < 6 {
        let [p, q] = ORDERS[t];
        out[t] = [0, 1 << p, (1 << p) | (1 << q), 7];
        t += 1;
    }
    out
};

#[cfg(test)]
mod tests {
    use super::KUHN;

    fn corner(code: usize) -> [f64; 3] {
        [
            (code & 1) as f64,
            ((code >> 1) & 1) as f64,
            ((code >> 2) & 1) as f64,
        ]
    }

    /// Unsigned volume of the tetrahedron with vertices `p`.
    fn volume(p: [[f64; 3]; 4]) -> f64 {
        let e = |i: usize| [0, 1, 2].map(|d| p[i][d] - p[0][d]);
        let (u, v, w) = (e(1), e(2), e(3));
        let det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0]);
        det.abs() / 6.0
    }

    #[test]
    fn six_tetrahedra_of_volume_one_sixth_fill_the_cube_without_overlap() {
        for t in KUHN {
            assert!((volume(t.map(corner)) - 1.0 / 6.0).abs() < 1e-15, "{t:?}");
        }
        // Volumes sum to the cube's, and a point in general position lies in exactly one
        // tetrahedron (its four sub-volumes add up to the tetrahedron's in that one only).
        let inside = |t: [usize; 4], x: [f64; 3]| {
            let pts = t.map(corner);
            let sub: f64 = (0..4)
                .map(|i| {
                    let mut q = pts;
                    q[i] = x;
                    volume(q)
                })
                .sum();
            (sub - volume(pts)).abs() < 1e-12
        };
        for x in [
            [0.13, 0.57, 0.91],
            [0.8, 0.3, 0.45],
            [0.21, 0.22, 0.6],
            [0.7, 0.9, 0.1],
        ] {
            assert_eq!(KUHN.iter().filter(|&&t| inside(t, x)).count(), 1, "{x:?}");
        }
    }

    #[test]
    fn each_tetrahedron_walks_the_cube_edges_from_corner_0_to_7() {
        for t in KUHN {
            assert_eq!((t[0], t[3]), (0, 7));
            for w in t.windows(2) {
                assert_eq!((w[0] ^ w[1]).count_ones(), 1, "{t:?}");
                assert_eq!(w[0] & w[1], w[0], "{t:?}");
            }
        }
    }
}
