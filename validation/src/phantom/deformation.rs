//! The ground-truth deformation cycle of the phantom.
//!
//! It is deliberately **not** the fitting model (linear elasticity): it is a smooth,
//! nearly isometric kinematic map, composed of, in this order,
//!
//! 1. a **twist** about the ear axis by τ(z) = a·τ_max·S((z − z_twist)/(L − z_twist));
//! 2. a **bend** about a hinge line across the pinna (parallel to y, at height z_h and
//!    depth x_n): above the hinge the reference line x = x_n is bent into a planar
//!    curve of curvature κ(s) = a·κ_max·S(s/w), s = z − z_h (the bend angle
//!    θ(s) = ∫κ rises with height), and a point at offset u = x − x_n goes to
//!    c(s) + u·N(s), with N the curve's normal (beam kinematics, plane sections stay
//!    plane);
//! 3. a **tilt** of the whole ear (base included) about the y axis through the origin
//!    by a·ψ_max, tip forward (+x).
//!
//! S is the quintic smoothstep (C², 0 → 1) and a(t) = sin²(π t/(N − 1)) the
//! amplitude at instant t of N: upright at t = 0 and t = N − 1, most bent at the
//! middle, smooth in time.
//!
//! **Why a tilt.** Gauss's theorema egregium forbids bending a transversely curved
//! shell (the horn) isometrically about a transverse hinge: the metric along the
//! generators changes by −κ·u, so the bend must stay small (κ_max = 8 m⁻¹ keeps the
//! largest edge-length change of the voxel mesh near 3 %); the twist changes lengths
//! only to second order. The tilt is exactly isometric and brings the tip displacement
//! above one wavelength at 80 kHz (4.3 mm). The truth file states both the total and
//! the non-rigid part of the motion.

/// Parameters of the cycle.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CycleParams {
    /// Number of instants (9: upright → most bent → upright).
    pub instants: usize,
    /// Maximum twist about the ear axis, rad.
    pub twist_rad: f64,
    /// Height where the twist starts, m.
    pub twist_start_m: f64,
    /// Maximum bend curvature, 1/m.
    pub bend_curvature_per_m: f64,
    /// Hinge height, m.
    pub hinge_height_m: f64,
    /// Hinge depth x_n (x of the neutral reference line), m.
    pub hinge_depth_m: f64,
    /// Length over which the curvature ramps up, m.
    pub bend_ramp_m: f64,
    /// Maximum whole-ear tilt about the y axis, rad.
    pub tilt_rad: f64,
    /// Ear length L (for the twist ramp), m.
    pub ear_length_m: f64,
}

impl CycleParams {
    /// The default cycle for an ear of the given length, mid-surface radius at the
    /// hinge `hinge_radius_m`.
    pub fn for_ear(ear_length_m: f64, hinge_radius_m: f64) -> Self {
        CycleParams {
            instants: 9,
            twist_rad: 14f64.to_radians(),
            twist_start_m: 4e-3,
            bend_curvature_per_m: 8.0,
            hinge_height_m: 10e-3,
            hinge_depth_m: -0.75 * hinge_radius_m,
            bend_ramp_m: 4e-3,
            tilt_rad: 12f64.to_radians(),
            ear_length_m,
        }
    }

    /// Amplitude a(t) ∈ [0, 1] at instant `t`.
    pub fn amplitude(&self, t: usize) -> f64 {
        if self.instants < 2 {
            return 0.0;
        }
        let x = std::f64::consts::PI * t as f64 / (self.instants - 1) as f64;
        x.sin().powi(2)
    }
}

/// Quintic smoothstep on [0, 1], clamped.
pub fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
}

/// The map of one instant, with the bent reference curve tabulated.
pub struct InstantMap {
    params: CycleParams,
    amplitude: f64,
    step: f64,
    /// θ(s), c_x(s), c_z(s) at s = i·step.
    table: Vec<[f64; 3]>,
}

impl InstantMap {
    /// The map at amplitude `a`.
    pub fn new(params: &CycleParams, amplitude: f64) -> Self {
        let length = (params.ear_length_m - params.hinge_height_m).max(0.0) + 5e-3;
        let n = 8192;
        let step = length / n as f64;
        let kappa =
            |s: f64| amplitude * params.bend_curvature_per_m * smoothstep(s / params.bend_ramp_m);
        let mut table = Vec::with_capacity(n + 1);
        let (mut theta, mut cx, mut cz) = (0.0f64, 0.0f64, 0.0f64);
        table.push([0.0, 0.0, 0.0]);
        for i in 0..n {
            let (s0, s1) = (i as f64 * step, (i + 1) as f64 * step);
            // Trapezoid for θ, then trapezoid for the curve with the two θ values.
            let theta1 = theta + 0.5 * step * (kappa(s0) + kappa(s1));
            cx += 0.5 * step * (theta.sin() + theta1.sin());
            cz += 0.5 * step * (theta.cos() + theta1.cos());
            theta = theta1;
            table.push([theta, cx, cz]);
        }
        InstantMap {
            params: params.clone(),
            amplitude,
            step,
            table,
        }
    }

    fn curve(&self, s: f64) -> [f64; 3] {
        let x = (s / self.step).max(0.0);
        let i = (x.floor() as usize).min(self.table.len() - 2);
        let f = x - i as f64;
        let (a, b) = (self.table[i], self.table[i + 1]);
        [0, 1, 2].map(|d| a[d] + f * (b[d] - a[d]))
    }

    /// Where the material point `p` (undeformed, CT frame) is at this instant.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let c = &self.params;
        let a = self.amplitude;
        let [mut x, mut y, mut z] = p;
        // 1. twist
        let tau = a
            * c.twist_rad
            * smoothstep((z - c.twist_start_m) / (c.ear_length_m - c.twist_start_m));
        let (st, ct) = tau.sin_cos();
        (x, y) = (ct * x - st * y, st * x + ct * y);
        // 2. bend above the hinge
        if z > c.hinge_height_m {
            let s = z - c.hinge_height_m;
            let u = x - c.hinge_depth_m;
            let [theta, cx, cz] = self.curve(s);
            let (sn, cs) = theta.sin_cos();
            x = c.hinge_depth_m + cx + u * cs;
            z = c.hinge_height_m + cz - u * sn;
        }
        // 3. tilt about the y axis, tip toward +x
        let (sp, cp) = (a * c.tilt_rad).sin_cos();
        [cp * x + sp * z, y, -sp * x + cp * z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_instants_are_the_identity_and_the_cycle_is_symmetric() {
        let c = CycleParams::for_ear(22e-3, 4.8e-3);
        assert_eq!(c.amplitude(0), 0.0);
        assert!((c.amplitude(4) - 1.0).abs() < 1e-15);
        assert!((c.amplitude(1) - c.amplitude(7)).abs() < 1e-15);
        let m = InstantMap::new(&c, 0.0);
        let p = [-3e-3, 1e-3, 15e-3];
        let q = m.apply(p);
        for d in 0..3 {
            assert!((p[d] - q[d]).abs() < 1e-15);
        }
    }

    #[test]
    fn bend_preserves_length_along_the_reference_line() {
        // Pure bend (no twist or tilt): a vertical segment on the reference line keeps
        // its length — the kinematics are isometric there (strain −κu vanishes at u=0).
        let mut c = CycleParams::for_ear(22e-3, 4.8e-3);
        c.twist_rad = 0.0;
        c.tilt_rad = 0.0;
        c.bend_curvature_per_m = 40.0;
        let m = InstantMap::new(&c, 1.0);
        let n = 2000;
        let mut length = 0.0;
        let mut prev = m.apply([c.hinge_depth_m, 0.0, 10e-3]);
        for i in 1..=n {
            let z = 10e-3 + 10e-3 * i as f64 / n as f64;
            let q = m.apply([c.hinge_depth_m, 0.0, z]);
            length +=
                ((q[0] - prev[0]).powi(2) + (q[1] - prev[1]).powi(2) + (q[2] - prev[2]).powi(2))
                    .sqrt();
            prev = q;
        }
        assert!((length - 10e-3).abs() < 1e-8, "length {length}");
        // and the tip of that line has moved forward (+x) by about κ-bent amounts
        assert!(prev[0] - c.hinge_depth_m > 1e-3);
    }
}
