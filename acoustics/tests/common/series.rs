//! Independent analytic series for tests and examples of `acoustics` (the project's
//! reference implementation is `validation::analytic`; this copy exists so the crate's
//! tests do not depend on it). Checked against validation/reference/farfield_directivity.json.
#![allow(dead_code)]

use num_complex::Complex64;
use std::f64::consts::PI;

/// Spherical Bessel j_0..=n_max at x > 0 (Miller downward recurrence, normalised by j_0).
pub fn sph_j(n_max: usize, x: f64) -> Vec<f64> {
    let start = n_max + 20 + x as usize + 20;
    let mut j = vec![0.0; start + 2];
    j[start + 1] = 0.0;
    j[start] = 1e-300;
    for n in (1..=start).rev() {
        j[n - 1] = (2 * n + 1) as f64 / x * j[n] - j[n + 1];
        if j[n - 1].abs() > 1e250 {
            for v in j.iter_mut() {
                *v *= 1e-250;
            }
        }
    }
    let scale = (x.sin() / x) / j[0];
    j.truncate(n_max + 1);
    j.iter().map(|v| v * scale).collect()
}

/// Spherical Bessel y_0..=n_max (upward recurrence, stable).
pub fn sph_y(n_max: usize, x: f64) -> Vec<f64> {
    let mut y = vec![0.0; n_max + 2];
    y[0] = -x.cos() / x;
    y[1] = -x.cos() / (x * x) - x.sin() / x;
    for n in 1..=n_max {
        y[n + 1] = (2 * n + 1) as f64 / x * y[n] - y[n - 1];
    }
    y.truncate(n_max + 1);
    y
}

/// h_n = j_n + i y_n and derivatives f_n' = f_{n−1} − (n+1)/x f_n.
pub fn sph_h_and_dh(n_max: usize, x: f64) -> (Vec<Complex64>, Vec<Complex64>, Vec<f64>, Vec<f64>) {
    let j = sph_j(n_max + 1, x);
    let y = sph_y(n_max + 1, x);
    let mut h = Vec::new();
    let mut dh = Vec::new();
    let mut dj = Vec::new();
    for n in 0..=n_max {
        h.push(Complex64::new(j[n], y[n]));
        // f_n' = n/x f_n − f_{n+1}
        let djn = n as f64 / x * j[n] - j[n + 1];
        let dyn_ = n as f64 / x * y[n] - y[n + 1];
        dh.push(Complex64::new(djn, dyn_));
        dj.push(djn);
    }
    (h, dh, j[..=n_max].to_vec(), dj)
}

/// Legendre P_0..=n at x.
pub fn legendre(n_max: usize, x: f64) -> Vec<f64> {
    let mut p = vec![1.0, x];
    for n in 1..n_max {
        p.push(((2 * n + 1) as f64 * x * p[n] - n as f64 * p[n - 1]) / (n + 1) as f64);
    }
    p.truncate(n_max + 1);
    p
}

fn terms(ka: f64) -> usize {
    (ka + 4.05 * ka.cbrt() + 10.0).ceil() as usize
}

/// Far field of a unit monopole at r0 on the +z axis outside a rigid sphere of radius a.
pub fn sphere_monopole(ka: f64, r0_over_a: f64, theta: f64) -> Complex64 {
    let nmax = terms(ka * r0_over_a.max(1.0));
    let (_, dha, _, dja) = sph_h_and_dh(nmax, ka);
    let (hr, _, jr, _) = sph_h_and_dh(nmax, ka * r0_over_a);
    let p = legendre(nmax, theta.cos());
    let mut s = Complex64::new(0.0, 0.0);
    let mi = Complex64::new(0.0, -1.0);
    for n in 0..=nmax {
        let c = jr[n] - dja[n] * hr[n] / dha[n];
        s += (2 * n + 1) as f64 * mi.powu(n as u32) * c * p[n];
    }
    s / (4.0 * PI)
}

/// Far field (up to a constant) of a rigid sphere whose polar cap θ < α vibrates radially.
pub fn sphere_cap(ka: f64, alpha: f64, theta: f64) -> Complex64 {
    let nmax = terms(ka);
    let (_, dha, _, _) = sph_h_and_dh(nmax, ka);
    let pa = legendre(nmax + 1, alpha.cos());
    let p = legendre(nmax, theta.cos());
    let mi = Complex64::new(0.0, -1.0);
    let mut s = Complex64::new(0.0, 0.0);
    for n in 0..=nmax {
        let cn = if n == 0 {
            1.0 - alpha.cos()
        } else {
            (pa[n - 1] - pa[n + 1]) / (2 * n + 1) as f64
        };
        let gn = (2 * n + 1) as f64 / 2.0 * cn;
        s += mi.powu(n as u32) * gn / dha[n] * p[n];
    }
    s
}

/// Bessel J1 by the trapezoid rule on its integral (spectrally accurate).
pub fn bessel_j1(x: f64) -> f64 {
    let m = 200;
    let mut s = 0.0;
    for i in 0..m {
        let t = PI * (i as f64 + 0.5) / m as f64;
        s += (t - x * t.sin()).cos();
    }
    s / m as f64
}

/// Baffled piston |2J1(x)/x|, x = ka sin θ.
pub fn piston(ka: f64, theta: f64) -> f64 {
    let x = ka * theta.sin();
    if x.abs() < 1e-8 {
        1.0
    } else {
        (2.0 * bessel_j1(x) / x).abs()
    }
}

/// Gains in dB normalised to 0 dB max.
pub fn gain_db(mag: &[f64]) -> Vec<f64> {
    let m = mag.iter().cloned().fold(0.0, f64::max);
    mag.iter().map(|v| 20.0 * (v / m).log10()).collect()
}

/// RMS dB difference over entries where the reference gain > −20 dB.
pub fn rms_db(reference: &[f64], test: &[f64]) -> f64 {
    let mut s = 0.0;
    let mut n = 0;
    for (r, t) in reference.iter().zip(test) {
        if *r > -20.0 {
            s += (r - t).powi(2);
            n += 1;
        }
    }
    (s / n as f64).sqrt()
}
