//! The phantom's shape: an obliquely truncated horn (the pinna model of the
//! bat-biosonar literature) with transverse ridges, an antitragus and a base plate.
//!
//! Frame (the CT frame): the horn's axis is +z, its base at z = 0; azimuth φ about
//! the axis is measured from +x, and the opening faces +x (after PCA alignment the ear
//! faces +x, thesis A.3.1). Angles "from the back" are φ_b = φ − π wrapped to (−π, π].
//!
//! - **Wall**: the shell between two coaxial cones. Mid-surface radius
//!   r_m(z) = r_base + z·tan α; the wall spans r_m ± t/(2 cos α) radially, so its
//!   thickness *normal* to the wall is t. Transverse ridges on the inner face add
//!   a Gaussian bump a·exp(−((z − z_k)/w)²) to the inner side.
//! - **Oblique truncation**: the wall exists below the edge height
//!   z_edge(φ_b) = L − (L − z_front)·(|φ_b|/φ_main)^p for |φ_b| ≤ φ_main (the tilted cut,
//!   shaped so that the tip is pointed), where L is the ear length.
//! - **Antitragus and notch**: in front (|φ| ≤ φ_notch, facing +x) the wall is cut down
//!   to the notch height z_notch, except for the antitragus lobe |φ| ≤ φ_at whose flat
//!   top is at z_at. A horizontal plane swept down from the tip therefore meets one
//!   piece above z_at and first meets **two separate pieces just below z_at**
//!   (thesis A.3.3): the main pinna and the antitragus. Below z_notch the horn is a
//!   closed ring again.
//! - **Base**: a plate z ∈ [−t_base, 0), radius r_base + base_margin, where the ear
//!   meets the head; it closes the horn at the bottom.
//! - **Ear-canal entrance**: a point on the axis at height z_canal, in air inside the
//!   horn.

use std::f64::consts::PI;

/// Dimensions of the phantom ear, metres and radians.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EarShape {
    /// Ear length: height of the tip above the base, m (default 22 mm).
    pub length_m: f64,
    /// Mid-surface radius at the base, m.
    pub base_radius_m: f64,
    /// Cone slope tan α (radius growth per unit height).
    pub cone_slope: f64,
    /// Wall thickness normal to the wall, m (0.4–0.6 mm in a horseshoe bat).
    pub wall_m: f64,
    /// Height of the front edge of the main pinna, m.
    pub front_edge_m: f64,
    /// Half-angle from the back of the main pinna's edge curve, rad.
    pub main_half_angle_rad: f64,
    /// Exponent of the edge curve (< 1: pointed tip).
    pub edge_exponent: f64,
    /// Half-angle (from +x) of the notch + antitragus region, rad.
    pub notch_half_angle_rad: f64,
    /// Half-angle (from +x) of the antitragus lobe, rad.
    pub antitragus_half_angle_rad: f64,
    /// Bottom of the notch, m.
    pub notch_height_m: f64,
    /// Top of the antitragus, m: the plane sweep's two-piece height.
    pub antitragus_top_m: f64,
    /// Heights of the transverse ridges on the inner face, m.
    pub ridge_heights_m: Vec<f64>,
    /// Ridge height (inward bump), m.
    pub ridge_amplitude_m: f64,
    /// Ridge half-width (Gaussian), m.
    pub ridge_width_m: f64,
    /// Thickness of the base plate, m.
    pub base_thickness_m: f64,
    /// Radial extent of the base plate beyond the base radius, m.
    pub base_margin_m: f64,
    /// Height of the ear-canal entrance on the axis, m.
    pub canal_height_m: f64,
}

impl Default for EarShape {
    fn default() -> Self {
        EarShape {
            length_m: 22e-3,
            base_radius_m: 2.6e-3,
            cone_slope: 0.22,
            wall_m: 0.5e-3,
            front_edge_m: 7e-3,
            main_half_angle_rad: 140f64.to_radians(),
            edge_exponent: 0.7,
            notch_half_angle_rad: 40f64.to_radians(),
            antitragus_half_angle_rad: 28f64.to_radians(),
            notch_height_m: 2.5e-3,
            antitragus_top_m: 5e-3,
            ridge_heights_m: vec![9e-3, 12e-3, 15e-3, 18e-3],
            ridge_amplitude_m: 0.25e-3,
            ridge_width_m: 0.35e-3,
            base_thickness_m: 0.8e-3,
            base_margin_m: 3e-3,
            canal_height_m: 2e-3,
        }
    }
}

/// Angle from the back, φ_b = φ − π wrapped to (−π, π].
pub fn angle_from_back(phi: f64) -> f64 {
    let mut a = phi - PI;
    if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

impl EarShape {
    /// Mid-surface radius r_m(z).
    pub fn mid_radius(&self, z: f64) -> f64 {
        self.base_radius_m + z * self.cone_slope
    }

    /// Radial half-thickness t/(2 cos α).
    pub fn radial_half_wall(&self) -> f64 {
        0.5 * self.wall_m * (1.0 + self.cone_slope * self.cone_slope).sqrt()
    }

    /// Inward ridge bump at height z.
    pub fn ridge(&self, z: f64) -> f64 {
        self.ridge_heights_m
            .iter()
            .map(|zk| self.ridge_amplitude_m * (-((z - zk) / self.ridge_width_m).powi(2)).exp())
            .sum()
    }

    /// Inner-surface radius (the concave face that carries the landmarks).
    pub fn inner_radius(&self, z: f64) -> f64 {
        self.mid_radius(z) - self.radial_half_wall() - self.ridge(z)
    }

    /// Outer-surface radius.
    pub fn outer_radius(&self, z: f64) -> f64 {
        self.mid_radius(z) + self.radial_half_wall()
    }

    /// Height of the upper edge of the wall at azimuth φ (from +x).
    pub fn edge_height(&self, phi: f64) -> f64 {
        let from_back = angle_from_back(phi).abs();
        let from_front = PI - from_back;
        if from_front <= self.antitragus_half_angle_rad {
            // Flat-topped lobe (a superellipse of exponent 4).
            let q = from_front / self.antitragus_half_angle_rad;
            self.notch_height_m
                + (self.antitragus_top_m - self.notch_height_m)
                    * (1.0 - q.powi(4)).max(0.0).powf(0.25)
        } else if from_front <= self.notch_half_angle_rad {
            self.notch_height_m
        } else {
            let q = (from_back / self.main_half_angle_rad).min(1.0);
            self.length_m - (self.length_m - self.front_edge_m) * q.powf(self.edge_exponent)
        }
    }

    /// Whether a point is tissue.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let [x, y, z] = p;
        let rho = (x * x + y * y).sqrt();
        if z < 0.0 {
            return z >= -self.base_thickness_m && rho <= self.base_radius_m + self.base_margin_m;
        }
        if z > self.length_m {
            return false;
        }
        if rho > self.outer_radius(z) || rho < self.inner_radius(z) {
            return false;
        }
        z <= self.edge_height(y.atan2(x))
    }

    /// Axis-aligned bounding box `(min, max)` of the tissue, metres.
    pub fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let r = self
            .outer_radius(self.length_m)
            .max(self.base_radius_m + self.base_margin_m);
        ([-r, -r, -self.base_thickness_m], [r, r, self.length_m])
    }

    /// Point on the inner face at azimuth φ and height z.
    pub fn inner_point(&self, phi: f64, z: f64) -> [f64; 3] {
        let r = self.inner_radius(z);
        [r * phi.cos(), r * phi.sin(), z]
    }

    /// Unit normal of the inner face pointing into the air inside the horn
    /// (ridges neglected: they tilt it by at most a few degrees).
    pub fn inner_normal(&self, phi: f64) -> [f64; 3] {
        let s = self.cone_slope;
        let n = (1.0 + s * s).sqrt();
        [-phi.cos() / n, -phi.sin() / n, s / n]
    }

    /// The ear-canal entrance, metres.
    pub fn ear_canal(&self) -> [f64; 3] {
        [0.0, 0.0, self.canal_height_m]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_has_tip_at_back_and_antitragus_in_front() {
        let s = EarShape::default();
        assert!((s.edge_height(PI) - s.length_m).abs() < 1e-15);
        assert!((s.edge_height(0.0) - s.antitragus_top_m).abs() < 1e-15);
        assert!((s.edge_height(35f64.to_radians()) - s.notch_height_m).abs() < 1e-15);
        // The ear canal is in air.
        assert!(!s.contains(s.ear_canal()));
        // A point in the middle of the back wall is tissue.
        let z = 8e-3;
        assert!(s.contains([-s.mid_radius(z), 0.0, z]));
    }
}
