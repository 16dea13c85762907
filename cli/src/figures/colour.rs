//! Colour maps: viridis (sequential values) and blue → red (frequency order).

use plotters::style::RGBColor;

/// Viridis anchor colours at t = 0, 1/8, …, 1 (matplotlib's table, sampled).
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

fn lerp_table(table: &[(u8, u8, u8)], t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (table.len() - 1) as f64;
    let i = (x.floor() as usize).min(table.len() - 2);
    let f = x - i as f64;
    let (a, b) = (table[i], table[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Viridis at t ∈ [0, 1] (clamped; NaN → the low end).
pub fn viridis(t: f64) -> RGBColor {
    lerp_table(&VIRIDIS, t)
}

/// Blue (t = 0, lowest frequency) → purple → red (t = 1, highest frequency).
pub fn blue_red(t: f64) -> RGBColor {
    lerp_table(&[(20, 40, 230), (140, 40, 170), (230, 20, 20)], t)
}

/// Colour `i` of `n` in blue → red order.
pub fn blue_red_index(i: usize, n: usize) -> RGBColor {
    if n <= 1 {
        blue_red(0.0)
    } else {
        blue_red(i as f64 / (n - 1) as f64)
    }
}

/// Scales a colour's brightness by `s` ∈ [0, 1].
pub fn shade(c: RGBColor, s: f64) -> RGBColor {
    let s = s.clamp(0.0, 1.0);
    RGBColor(
        (c.0 as f64 * s).round() as u8,
        (c.1 as f64 * s).round() as u8,
        (c.2 as f64 * s).round() as u8,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_colour_ends() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), RGBColor(68, 1, 84));
        assert_eq!(blue_red_index(0, 5), RGBColor(20, 40, 230));
        assert_eq!(blue_red_index(4, 5), RGBColor(230, 20, 20));
    }
}
