//! HEALPix equal-area grid (Górski et al. 2005), NESTED pixel order, written here.
//!
//! The sphere is cut into 12 base faces, each into nside × nside pixels, all of solid
//! angle ΔΩ = 4π / (12 nside²). Pixel `(face, ix, iy)` has NESTED index
//! `face·nside² + interleave(ix, iy)` (bit i of ix → bit 2i, bit i of iy → bit 2i+1), so
//! nside must be a power of two.
//!
//! Face coordinates (x, y) ∈ [0, 1]² map to the sphere by (with jr = J_r(face) − x − y and
//! z = cos of the colatitude):
//!
//! ```text
//!   jr < 1 (north cap):   z = 1 − jr²/3,        φ = (π/4)(J_p·jr + x − y)/jr
//!   jr > 3 (south cap):   z = (4 − jr)²/3 − 1,  φ = (π/4)(J_p·(4−jr) + x − y)/(4−jr)
//!   otherwise:            z = (2 − jr)·2/3,     φ = (π/4)(J_p + x − y)
//! ```
//!
//! J_r = (2,2,2,2,3,3,3,3,4,4,4,4), J_p = (1,3,5,7,0,2,4,6,1,3,5,7); pixel centres are at
//! x = (ix + ½)/nside, y = (iy + ½)/nside. `locate` is the standard inverse (ang2pix).
//!
//! Neighbours (8-connectivity, 7 at the 8 points where three faces meet) are found once at
//! construction, geometrically: every pixel that contains a point within a small circle
//! around one of the pixel's four corners touches that corner.

use crate::error::{LobesError, Result};
use crate::grid::{Direction, SphericalGrid};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

const JRLL: [i64; 12] = [2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4];
const JPLL: [i64; 12] = [1, 3, 5, 7, 0, 2, 4, 6, 1, 3, 5, 7];

/// HEALPix grid of a given nside (power of two), NESTED order, with neighbour lists.
#[derive(Clone, Debug)]
pub struct HealpixGrid {
    nside: usize,
    order: u32,
    centres: Vec<Direction>,
    /// Up to 8 neighbours per pixel; `u32::MAX` marks an unused slot.
    neighbours: Vec<[u32; 8]>,
}

fn spread_bits(v: u64) -> u64 {
    let mut r = 0u64;
    for b in 0..32 {
        r |= ((v >> b) & 1) << (2 * b);
    }
    r
}

fn compress_bits(v: u64) -> u64 {
    let mut r = 0u64;
    for b in 0..32 {
        r |= ((v >> (2 * b)) & 1) << b;
    }
    r
}

impl HealpixGrid {
    /// A grid of 12·nside² pixels; nside must be a power of two in 1..=8192.
    pub fn new(nside: usize) -> Result<Self> {
        if nside == 0 || !nside.is_power_of_two() || nside > 8192 {
            return Err(LobesError::InvalidGrid(format!(
                "HEALPix nside {nside}: expected a power of two from 1 to 8192"
            )));
        }
        let order = nside.trailing_zeros();
        let mut g = Self {
            nside,
            order,
            centres: Vec::new(),
            neighbours: Vec::new(),
        };
        let npix = 12 * nside * nside;
        g.centres = (0..npix)
            .map(|p| {
                let (f, ix, iy) = g.nest2xyf(p);
                let x = (ix as f64 + 0.5) / nside as f64;
                let y = (iy as f64 + 0.5) / nside as f64;
                g.face_to_direction(f, x, y)
            })
            .collect();
        g.neighbours = (0..npix).map(|p| g.find_neighbours(p)).collect();
        Ok(g)
    }

    /// nside.
    pub fn nside(&self) -> usize {
        self.nside
    }

    /// NESTED index → (face, ix, iy).
    pub fn nest2xyf(&self, p: usize) -> (usize, usize, usize) {
        let npface = self.nside * self.nside;
        let f = p / npface;
        let r = (p % npface) as u64;
        (f, compress_bits(r) as usize, compress_bits(r >> 1) as usize)
    }

    /// (face, ix, iy) → NESTED index.
    pub fn xyf2nest(&self, f: usize, ix: usize, iy: usize) -> usize {
        f * self.nside * self.nside
            + (spread_bits(ix as u64) | (spread_bits(iy as u64) << 1)) as usize
    }

    /// Continuous face coordinates (x, y) ∈ [0,1]² of face `f` → direction.
    pub fn face_to_direction(&self, f: usize, x: f64, y: f64) -> Direction {
        let jr = JRLL[f] as f64 - x - y;
        let (z, nr) = if jr < 1.0 {
            (1.0 - jr * jr / 3.0, jr)
        } else if jr > 3.0 {
            let nr = 4.0 - jr;
            (nr * nr / 3.0 - 1.0, nr)
        } else {
            ((2.0 - jr) * 2.0 / 3.0, 1.0)
        };
        let mut tmp = JPLL[f] as f64 * nr + x - y;
        if tmp < 0.0 {
            tmp += 8.0;
        }
        if tmp >= 8.0 {
            tmp -= 8.0;
        }
        let phi = if nr < 1e-15 {
            0.0
        } else {
            FRAC_PI_4 * tmp / nr
        };
        let mut az = phi;
        if az > PI {
            az -= 2.0 * PI;
        }
        Direction::new(az, z.clamp(-1.0, 1.0).asin())
    }

    fn find_neighbours(&self, p: usize) -> [u32; 8] {
        let (f, ix, iy) = self.nest2xyf(p);
        let ns = self.nside as f64;
        // Pixel size ~ sqrt(ΔΩ); probe circles of 1e-4 of it.
        let eps = 1e-4 * (4.0 * PI / (12.0 * ns * ns)).sqrt();
        let mut out = [u32::MAX; 8];
        let mut count = 0;
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let corner = Vector3::from(
                self.face_to_direction(f, (ix as f64 + dx) / ns, (iy as f64 + dy) / ns)
                    .to_unit(),
            );
            let (t1, t2) = tangent_basis(corner);
            for k in 0..16 {
                let a = 2.0 * PI * (k as f64 + 0.5) / 16.0;
                let (s, co) = a.sin_cos();
                let q = corner + (t1 * co + t2 * s) * eps;
                let j = self.locate(Direction::from_vector(q.into())) as u32;
                if j as usize != p && !out[..count].contains(&j) && count < 8 {
                    out[count] = j;
                    count += 1;
                }
            }
        }
        out[..count].sort_unstable();
        out
    }

    /// Pixel index of a direction (HEALPix ang2pix, NESTED).
    fn ang2pix(&self, d: Direction) -> usize {
        let ns = self.nside as i64;
        let z = d.el.sin();
        let za = z.abs();
        let mut phi = d.az.rem_euclid(2.0 * PI);
        if phi >= 2.0 * PI {
            phi = 0.0;
        }
        let tt = phi / FRAC_PI_2; // [0, 4)
        if za <= 2.0 / 3.0 {
            let temp1 = ns as f64 * (0.5 + tt);
            let temp2 = ns as f64 * (z * 0.75);
            let jp = (temp1 - temp2).floor() as i64;
            let jm = (temp1 + temp2).floor() as i64;
            let ifp = jp >> self.order;
            let ifm = jm >> self.order;
            let face = if ifp == ifm {
                (ifp | 4) as usize
            } else if ifp < ifm {
                ifp as usize
            } else {
                (ifm + 8) as usize
            };
            let ix = (jm & (ns - 1)) as usize;
            let iy = (ns - (jp & (ns - 1)) - 1) as usize;
            self.xyf2nest(face, ix, iy)
        } else {
            let ntt = (tt.floor() as i64).min(3);
            let tp = tt - ntt as f64;
            // sqrt(3(1 − |z|)) computed from cos(el) for accuracy near the pole.
            let ce = d.el.cos();
            let one_minus_za = ce * ce / (1.0 + za);
            let tmp = ns as f64 * (3.0 * one_minus_za).sqrt();
            let jp = ((tp * tmp).floor() as i64).min(ns - 1);
            let jm = (((1.0 - tp) * tmp).floor() as i64).min(ns - 1);
            if z >= 0.0 {
                self.xyf2nest(ntt as usize, (ns - jm - 1) as usize, (ns - jp - 1) as usize)
            } else {
                self.xyf2nest(ntt as usize + 8, jp as usize, jm as usize)
            }
        }
    }
}

/// An orthonormal basis `(t₁, t₂)` of the tangent plane at the unit vector `u`.
fn tangent_basis(u: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if u[2].abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let t1 = u.cross(&helper).normalize();
    (t1, u.cross(&t1))
}

impl SphericalGrid for HealpixGrid {
    fn len(&self) -> usize {
        12 * self.nside * self.nside
    }

    fn centre(&self, i: usize) -> Direction {
        self.centres[i]
    }

    fn solid_angle(&self, _i: usize) -> f64 {
        4.0 * PI / self.len() as f64
    }

    fn neighbours(&self, i: usize, out: &mut Vec<usize>) {
        out.clear();
        out.extend(
            self.neighbours[i]
                .iter()
                .take_while(|&&j| j != u32::MAX)
                .map(|&j| j as usize),
        );
    }

    fn locate(&self, d: Direction) -> usize {
        self.ang2pix(d)
    }

    /// Local linear least squares: the field is fitted as a + b·ξ + c·η over the pixel
    /// containing `d` and its neighbours (ξ, η: gnomonic tangent-plane coordinates about
    /// `d`), and `a` is returned. Exact for fields linear in the tangent plane, second
    /// order for smooth fields.
    fn interpolate(&self, values: &[f64], d: Direction) -> f64 {
        let p = self.ang2pix(d);
        let u = Vector3::from(d.to_unit());
        let (t1, t2) = tangent_basis(u);
        let mut m = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        let mut add = |j: usize| {
            let c = Vector3::from(self.centres[j].to_unit());
            let dot = c.dot(&u);
            let row = Vector3::new(1.0, c.dot(&t1) / dot, c.dot(&t2) / dot);
            m += row * row.transpose();
            rhs += row * values[j];
        };
        add(p);
        for &j in self.neighbours[p].iter().take_while(|&&j| j != u32::MAX) {
            add(j as usize);
        }
        // The 3×3 normal equations; too few distinct neighbours: the pixel's own value.
        if m.determinant().abs() < 1e-300 {
            return values[p];
        }
        m.lu().solve(&rhs).map_or(values[p], |a| a[0])
    }

    fn describe(&self) -> String {
        format!("healpix nside {}", self.nside)
    }

    /// k × k sub-pixels equal in face coordinates; the HEALPix projection is equal-area in
    /// them, so each has solid angle ΔΩ/k².
    fn subcell_points(&self, i: usize, k: usize, out: &mut Vec<(Direction, f64)>) {
        out.clear();
        let (f, ix, iy) = self.nest2xyf(i);
        let ns = self.nside as f64;
        let w = self.solid_angle(i) / (k * k) as f64;
        for a in 0..k {
            for b in 0..k {
                let x = (ix as f64 + (a as f64 + 0.5) / k as f64) / ns;
                let y = (iy as f64 + (b as f64 + 0.5) / k as f64) / ns;
                out.push((self.face_to_direction(f, x, y), w));
            }
        }
    }
}
