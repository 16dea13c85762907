//! Beampattern maps in the Hammer–Aitoff equal-area projection (thesis Fig. 6.1, 6.8).
//!
//! Hammer projection of longitude λ (azimuth) and latitude φ (elevation) on the unit
//! sphere:
//!
//! ```text
//!   x = 2√2 cos φ sin(λ/2) / √(1 + cos φ cos(λ/2)),   y = √2 sin φ / √(1 + cos φ cos(λ/2))
//! ```
//!
//! so the map is the ellipse (x/2√2)² + (y/√2)² ≤ 1. Inverse, with
//! z = √(1 − (x/4)² − (y/2)²): λ = 2 atan2(z x, 2(2z² − 1)), φ = asin(z y).
//!
//! On the page the map is seen from behind the ear looking along +x (the direction the
//! aligned ear faces): positive azimuth (towards +y, the animal's left) is drawn on the
//! left, elevation up. Contours come from marching squares on the cell centres (columns
//! wrap at ±180°); region outlines are the 0.5 contour of the region's 0/1 mask.

use super::colour::{blue_red_index, viridis};
use super::data::{AzElGridSpec, BeampatternMapData, ContourPanelsData};
use super::{check_len, colour_bar, label_font, render, title_font, Figure, FigureFiles};
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::f64::consts::SQRT_2;
use std::path::Path;

/// Hammer projection of (azimuth, elevation) in degrees → unit-sphere map coordinates.
pub fn hammer(az_deg: f64, el_deg: f64) -> (f64, f64) {
    let l = az_deg.to_radians();
    let p = el_deg.to_radians();
    let d = (1.0 + p.cos() * (l / 2.0).cos()).sqrt();
    (
        2.0 * SQRT_2 * p.cos() * (l / 2.0).sin() / d,
        SQRT_2 * p.sin() / d,
    )
}

/// Inverse Hammer projection: map coordinates → (azimuth, elevation) in degrees, or
/// `None` outside the ellipse.
pub fn hammer_inverse(x: f64, y: f64) -> Option<(f64, f64)> {
    if (x / (2.0 * SQRT_2)).powi(2) + (y / SQRT_2).powi(2) > 1.0 + 1e-12 {
        return None;
    }
    let z = (1.0 - (x / 4.0).powi(2) - (y / 2.0).powi(2))
        .max(0.0)
        .sqrt();
    let l = 2.0 * (z * x).atan2(2.0 * (2.0 * z * z - 1.0));
    let p = (z * y).clamp(-1.0, 1.0).asin();
    Some((l.to_degrees(), p.to_degrees()))
}

/// Wraps an azimuth into [−180, 180).
fn wrap(az: f64) -> f64 {
    (az + 180.0).rem_euclid(360.0) - 180.0
}

/// Placement of a Hammer map in a drawing area (pixels).
#[derive(Clone, Copy, Debug)]
struct MapProj {
    cx: f64,
    cy: f64,
    /// Pixels per unit of map coordinates.
    s: f64,
}

impl MapProj {
    /// The largest map fitting a `w`×`h` box with `margin` pixels each side.
    fn fit(x0: f64, y0: f64, w: f64, h: f64, margin: f64) -> Self {
        let s = ((w - 2.0 * margin) / (4.0 * SQRT_2)).min((h - 2.0 * margin) / (2.0 * SQRT_2));
        MapProj {
            cx: x0 + w / 2.0,
            cy: y0 + h / 2.0,
            s: s.max(1.0),
        }
    }
    fn project(&self, az: f64, el: f64) -> (i32, i32) {
        let (x, y) = hammer(wrap(az), el);
        (
            (self.cx - self.s * x).round() as i32,
            (self.cy - self.s * y).round() as i32,
        )
    }
    fn unproject(&self, px: f64, py: f64) -> Option<(f64, f64)> {
        hammer_inverse((self.cx - px) / self.s, (self.cy - py) / self.s)
    }
}

/// One contour segment in (azimuth, elevation) degrees.
type Segment = ((f64, f64), (f64, f64));

/// Marching squares over cell centres of `grid` for `field` at `level`.
/// Columns wrap (the last column joins the first); no contour beyond the outer rows.
fn contour_segments(grid: &AzElGridSpec, field: &[f64], level: f64) -> Vec<Segment> {
    let (na, ne) = (grid.n_az, grid.n_el);
    let mut out = Vec::new();
    if ne < 2 || na < 2 {
        return out;
    }
    let val = |r: usize, c: usize| field[r * na + c % na];
    for r in 0..ne - 1 {
        for c in 0..na {
            let (az0, el0) = grid.centre(r, c);
            let (az1, el1) = (az0 + grid.d_az(), el0 + grid.d_el());
            // Corners counter-clockwise: 0 (az0, el0), 1 (az1, el0), 2 (az1, el1), 3 (az0, el1).
            let v = [val(r, c), val(r, c + 1), val(r + 1, c + 1), val(r + 1, c)];
            if v.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let p = [(az0, el0), (az1, el0), (az1, el1), (az0, el1)];
            let inside: Vec<bool> = v.iter().map(|&x| x >= level).collect();
            let edge_point = |a: usize, b: usize| {
                let t = ((level - v[a]) / (v[b] - v[a])).clamp(0.0, 1.0);
                (
                    p[a].0 + t * (p[b].0 - p[a].0),
                    p[a].1 + t * (p[b].1 - p[a].1),
                )
            };
            let crossings: Vec<usize> = (0..4)
                .filter(|&e| inside[e] != inside[(e + 1) % 4])
                .collect();
            let pts: Vec<(f64, f64)> = crossings
                .iter()
                .map(|&e| edge_point(e, (e + 1) % 4))
                .collect();
            match pts.len() {
                2 => out.push((pts[0], pts[1])),
                4 => {
                    // Saddle: decide by the centre value.
                    let centre = v.iter().sum::<f64>() / 4.0 >= level;
                    if centre == inside[0] {
                        out.push((pts[0], pts[3]));
                        out.push((pts[1], pts[2]));
                    } else {
                        out.push((pts[0], pts[1]));
                        out.push((pts[2], pts[3]));
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// Draws contour segments (skipping the few that cross the ±180° seam).
fn draw_segments<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    proj: &MapProj,
    segs: &[Segment],
    style: ShapeStyle,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for &((a0, e0), (a1, e1)) in segs {
        let (w0, w1) = (wrap(a0), wrap(a1));
        if (w0 - w1).abs() > 180.0 {
            continue;
        }
        area.draw(&PathElement::new(
            vec![proj.project(a0, e0), proj.project(a1, e1)],
            style,
        ))?;
    }
    Ok(())
}

/// Outline ellipse and graticule (every 30°), with labels when `labels`.
fn draw_frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    proj: &MapProj,
    labels: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let grey = RGBColor(150, 150, 150).mix(0.8).stroke_width(1);
    for k in -2..=2 {
        let el = 30.0 * k as f64;
        let pts: Vec<(i32, i32)> = (0..=72)
            .map(|i| proj.project(-179.999 + i as f64 * 359.998 / 72.0, el))
            .collect();
        area.draw(&PathElement::new(pts, grey))?;
    }
    for k in -5..=5 {
        let az = 30.0 * k as f64;
        let pts: Vec<(i32, i32)> = (0..=60)
            .map(|i| proj.project(az, -90.0 + i as f64 * 3.0))
            .collect();
        area.draw(&PathElement::new(pts, grey))?;
    }
    let outline: Vec<(i32, i32)> = (0..=120)
        .map(|i| proj.project(179.999, -90.0 + i as f64 * 1.5))
        .chain((0..=120).map(|i| proj.project(-179.999, 90.0 - i as f64 * 1.5)))
        .collect();
    area.draw(&PathElement::new(outline, BLACK.stroke_width(1)))?;
    if labels {
        let font = label_font(13);
        for k in [-150, -90, -30, 0, 30, 90, 150] {
            let (x, y) = proj.project(k as f64, 0.0);
            area.draw(&Text::new(
                format!("{k}°"),
                (x, y + 10),
                font.pos(Pos::new(HPos::Center, VPos::Center)),
            ))?;
        }
        for k in [-60, -30, 30, 60] {
            let (x, y) = proj.project(179.999, k as f64);
            area.draw(&Text::new(
                format!("{k}°"),
                (x - 4, y),
                font.pos(Pos::new(HPos::Right, VPos::Center)),
            ))?;
        }
        let (x, y) = proj.project(0.0, 90.0);
        area.draw(&Text::new(
            "elevation ↑, azimuth ← (CCW from +x)",
            (x, y - 6),
            font.pos(Pos::new(HPos::Center, VPos::Bottom)),
        ))?;
    }
    Ok(())
}

/// Fills the map with `colour_of(cell)`: per pixel (raster) or per cell polygon (vector).
fn fill_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    proj: &MapProj,
    grid: &AzElGridSpec,
    colour_of: &dyn Fn(usize) -> RGBColor,
    vector: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    if !vector || grid.len() > super::SVG_POLYGON_LIMIT {
        let (w, h) = area.dim_in_pixel();
        let mut img: Vec<Option<RGBColor>> = vec![None; (w * h) as usize];
        let x0 = (proj.cx - proj.s * 2.0 * SQRT_2).floor().max(0.0) as i32;
        let x1 = ((proj.cx + proj.s * 2.0 * SQRT_2).ceil() as i32).min(w as i32 - 1);
        let y0 = (proj.cy - proj.s * SQRT_2).floor().max(0.0) as i32;
        let y1 = ((proj.cy + proj.s * SQRT_2).ceil() as i32).min(h as i32 - 1);
        for py in y0..=y1 {
            for px in x0..=x1 {
                if let Some((az, el)) = proj.unproject(px as f64 + 0.5, py as f64 + 0.5) {
                    img[(py as u32 * w + px as u32) as usize] =
                        Some(colour_of(grid.cell_of(az, el)));
                }
            }
        }
        if vector {
            return super::embed_raster(area, &img);
        }
        for (k, c) in img.iter().enumerate() {
            if let Some(c) = c {
                area.draw_pixel(((k as u32 % w) as i32, (k as u32 / w) as i32), c)?;
            }
        }
        return Ok(());
    }
    let n_sub_az = (grid.d_az() / 5.0).ceil().max(1.0) as usize;
    let n_sub_el = (grid.d_el() / 5.0).ceil().max(1.0) as usize;
    for r in 0..grid.n_el {
        for c in 0..grid.n_az {
            let colour = colour_of(r * grid.n_az + c);
            let (azc, elc) = grid.centre(r, c);
            let (e0, e1) = (elc - grid.d_el() / 2.0, elc + grid.d_el() / 2.0);
            let a0 = wrap(azc - grid.d_az() / 2.0);
            let a1 = a0 + grid.d_az();
            // Split a cell that crosses the seam.
            let pieces: Vec<(f64, f64)> = if a1 > 180.0 {
                vec![(a0, 179.999), (-180.0, a1 - 360.0)]
            } else {
                vec![(a0, a1.min(179.999))]
            };
            for (p0, p1) in pieces {
                let mut pts = Vec::new();
                for i in 0..=n_sub_az {
                    pts.push(proj.project(p0 + (p1 - p0) * i as f64 / n_sub_az as f64, e0));
                }
                for i in 0..=n_sub_el {
                    pts.push(proj.project(p1, e0 + (e1 - e0) * i as f64 / n_sub_el as f64));
                }
                for i in 0..=n_sub_az {
                    pts.push(proj.project(p1 - (p1 - p0) * i as f64 / n_sub_az as f64, e1));
                }
                for i in 0..=n_sub_el {
                    pts.push(proj.project(p0, e1 - (e1 - e0) * i as f64 / n_sub_el as f64));
                }
                area.draw(&Polygon::new(pts, colour.filled()))?;
            }
        }
    }
    Ok(())
}

fn argmax(values: &[f64]) -> Option<usize> {
    values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

fn check_grid(grid: &AzElGridSpec) -> Result<()> {
    if grid.n_az < 3 || grid.n_el < 2 || !grid.az_start_deg.is_finite() {
        return Err(anyhow!(
            "grid: {}x{} cells from azimuth {}: expected n_az >= 3, n_el >= 2, finite az_start_deg",
            grid.n_az,
            grid.n_el,
            grid.az_start_deg
        ));
    }
    Ok(())
}

impl Figure for BeampatternMapData {
    fn size(&self) -> (u32, u32) {
        (1000, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        check_grid(&self.grid)?;
        let n = self.grid.len();
        check_len("gain_db", &self.gain_db, n)?;
        check_len("mainlobe", &self.mainlobe, n)?;
        check_len("sidelobe", &self.sidelobe, n)?;
        let imax = argmax(&self.gain_db).ok_or_else(|| anyhow!("gain_db: no finite value"))?;
        let gmax = self.gain_db[imax];
        let floor = self.floor_db.unwrap_or(-30.0).min(-1.0);
        let title = self.title.clone().unwrap_or_else(|| {
            format!(
                "Beampattern {:.1} kHz (dB re maximum)",
                self.frequency_hz / 1e3
            )
        });
        let root = root.titled(&title, title_font())?;
        let (w, h) = root.dim_in_pixel();
        let (map_area, bar_area) = root.split_horizontally(w as i32 - 110);
        let (mw, mh) = map_area.dim_in_pixel();
        let proj = MapProj::fit(0.0, 0.0, mw as f64, mh as f64 - 10.0, 40.0);
        let colour_of = |i: usize| viridis(1.0 - (self.gain_db[i] - gmax) / floor);
        fill_map(&map_area, &proj, &self.grid, &colour_of, vector)?;
        draw_frame(&map_area, &proj, true)?;

        let mask =
            |m: &[bool]| -> Vec<f64> { m.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect() };
        let main_segs = contour_segments(&self.grid, &mask(&self.mainlobe), 0.5);
        let side_segs = contour_segments(&self.grid, &mask(&self.sidelobe), 0.5);
        draw_segments(&map_area, &proj, &main_segs, WHITE.stroke_width(3))?;
        draw_segments(
            &map_area,
            &proj,
            &side_segs,
            RGBColor(255, 60, 60).stroke_width(3),
        )?;

        let (r, c) = (imax / self.grid.n_az, imax % self.grid.n_az);
        let (az, el) = self.grid.centre(r, c);
        let (x, y) = proj.project(az, el);
        map_area.draw(&Cross::new((x, y), 8, BLACK.stroke_width(3)))?;
        map_area.draw(&Cross::new((x, y), 7, WHITE.stroke_width(1)))?;

        // Legend under the map.
        let ly = (proj.cy + proj.s * SQRT_2 + 22.0) as i32;
        let lx = 20;
        let font = label_font(14);
        map_area.draw(&PathElement::new(
            vec![(lx, ly), (lx + 25, ly)],
            RGBColor(80, 80, 80).stroke_width(5),
        ))?;
        map_area.draw(&PathElement::new(
            vec![(lx, ly), (lx + 25, ly)],
            WHITE.stroke_width(3),
        ))?;
        map_area.draw(&Text::new(
            "mainlobe (−3 dB)",
            (lx + 30, ly),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        let lx2 = lx + 190;
        map_area.draw(&PathElement::new(
            vec![(lx2, ly), (lx2 + 25, ly)],
            RGBColor(255, 60, 60).stroke_width(3),
        ))?;
        map_area.draw(&Text::new(
            "sidelobes",
            (lx2 + 30, ly),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        let lx3 = lx2 + 130;
        map_area.draw(&Cross::new((lx3 + 8, ly), 6, BLACK.stroke_width(3)))?;
        map_area.draw(&Text::new(
            format!(
                "maximum ({:.0}°, {:.0}°), {:.1} dB",
                az + 0.0,
                el + 0.0,
                gmax + 0.0
            ),
            (lx3 + 22, ly),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        let _ = h;
        colour_bar(&bar_area, floor, 0.0, "dB", viridis)?;
        Ok(())
    }
}

/// Beampattern map with mainlobe/sidelobe contours and the maximum (thesis Fig. 6.1).
pub fn beampattern_map(data: &BeampatternMapData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

/// Width of one entry of the contour figure's frequency legend, pixels.
const LEGEND_STEP_PX: i32 = 110;

impl ContourPanelsData {
    fn columns(&self) -> usize {
        let n = self.panels.len().max(1);
        (n as f64).sqrt().ceil() as usize
    }

    /// The figure's frequencies, sorted, each once (they define the colours).
    fn frequencies(&self) -> Vec<f64> {
        let mut freqs: Vec<f64> = self
            .panels
            .iter()
            .flat_map(|p| p.maps.iter().map(|m| m.frequency_hz))
            .collect();
        freqs.sort_by(|a, b| a.total_cmp(b));
        freqs.dedup();
        freqs
    }
}

impl Figure for ContourPanelsData {
    fn size(&self) -> (u32, u32) {
        let cols = self.columns();
        let rows = self.panels.len().max(1).div_ceil(cols);
        // wide enough for the legend and the title when there are few panels
        let legend = LEGEND_STEP_PX as u32 * self.frequencies().len() as u32 + 40;
        (
            (cols as u32 * 420).max(legend).max(640),
            rows as u32 * 240 + 90,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        check_grid(&self.grid)?;
        if self.panels.is_empty() {
            return Err(anyhow!("panels: expected at least one instant"));
        }
        let level = self.level_db.unwrap_or(-6.0);
        let title = self
            .title
            .clone()
            .unwrap_or_else(|| format!("{level:.0} dB contours of all frequencies per instant"));
        let root = root.titled(&title, title_font())?;
        let (w, h) = root.dim_in_pixel();
        let (grid_area, legend_area) = root.split_vertically(h as i32 - 40);
        let cols = self.columns();
        let rows = self.panels.len().div_ceil(cols);
        let cells = grid_area.split_evenly((rows, cols));
        let freqs = self.frequencies();
        let colour_of_f = |f: f64| {
            let i = freqs.iter().position(|&g| g == f).unwrap_or(0);
            blue_red_index(i, freqs.len())
        };
        for (panel, area) in self.panels.iter().zip(cells.iter()) {
            let (pw, ph) = area.dim_in_pixel();
            let proj = MapProj::fit(0.0, 14.0, pw as f64, ph as f64 - 14.0, 12.0);
            draw_frame(area, &proj, false)?;
            for m in &panel.maps {
                check_len(
                    &format!("panel '{}' {} Hz gain_db", panel.label, m.frequency_hz),
                    &m.gain_db,
                    self.grid.len(),
                )?;
                let Some(i) = argmax(&m.gain_db) else {
                    continue;
                };
                let segs = contour_segments(&self.grid, &m.gain_db, m.gain_db[i] + level);
                draw_segments(
                    area,
                    &proj,
                    &segs,
                    colour_of_f(m.frequency_hz).stroke_width(2),
                )?;
            }
            area.draw(&Text::new(
                panel.label.clone(),
                (pw as i32 / 2, 2),
                label_font(15).pos(Pos::new(HPos::Center, VPos::Top)),
            ))?;
        }
        // Frequency legend.
        let font = label_font(14);
        let step = LEGEND_STEP_PX;
        let x0 = (w as i32 - step * freqs.len() as i32).max(0) / 2;
        for (k, &f) in freqs.iter().enumerate() {
            let x = x0 + k as i32 * step;
            let c = blue_red_index(k, freqs.len());
            legend_area.draw(&PathElement::new(
                vec![(x, 20), (x + 25, 20)],
                c.stroke_width(3),
            ))?;
            legend_area.draw(&Text::new(
                format!("{:.1} kHz", f / 1e3),
                (x + 30, 20),
                font.pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
        Ok(())
    }
}

/// −6 dB contours of all frequencies, one panel per instant (thesis Fig. 6.8).
pub fn contour_panels(data: &ContourPanelsData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: (f64, f64), b: (f64, f64)) -> bool {
        (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12
    }

    #[test]
    fn figures_hammer_known_points() {
        assert!(close(hammer(0.0, 0.0), (0.0, 0.0)));
        assert!(close(hammer(180.0, 0.0), (2.0 * SQRT_2, 0.0)));
        assert!(close(hammer(-180.0, 0.0), (-2.0 * SQRT_2, 0.0)));
        assert!(close(hammer(0.0, 90.0), (0.0, SQRT_2)));
        assert!(close(hammer(0.0, -90.0), (0.0, -SQRT_2)));
        // Poles project to the same point whatever the azimuth.
        assert!(close(hammer(123.0, 90.0), (0.0, SQRT_2)));
        // Equator at 90°: x = 2√2 sin 45° / √(1 + cos 45°).
        let x = 2.0 * SQRT_2 * (0.5f64).sqrt() / (1.0 + (0.5f64).sqrt()).sqrt();
        assert!(close(hammer(90.0, 0.0), (x, 0.0)));
    }

    #[test]
    fn figures_hammer_inverse_round_trip() {
        for az in [-170.0, -90.0, -30.0, 0.0, 45.0, 120.0, 175.0] {
            for el in [-80.0, -45.0, 0.0, 30.0, 85.0] {
                let (x, y) = hammer(az, el);
                let (a, e) = hammer_inverse(x, y).unwrap();
                assert!(
                    (a - az).abs() < 1e-9 && (e - el).abs() < 1e-9,
                    "{az} {el} -> {a} {e}"
                );
            }
        }
        assert!(hammer_inverse(2.9, 0.0).is_none());
        assert!(hammer_inverse(0.0, 1.5).is_none());
    }

    #[test]
    fn figures_hammer_equal_area() {
        // Area of the ellipse = 4π (unit sphere), so a cap's pixel share equals its solid angle share.
        let n = 800;
        let (mut inside, mut north) = (0usize, 0usize);
        for i in 0..n {
            for j in 0..n / 2 {
                let x = -2.0 * SQRT_2 + 4.0 * SQRT_2 * (i as f64 + 0.5) / n as f64;
                let y = -SQRT_2 + 2.0 * SQRT_2 * (j as f64 + 0.5) / (n / 2) as f64;
                if let Some((_, el)) = hammer_inverse(x, y) {
                    inside += 1;
                    if el > 30.0 {
                        north += 1;
                    }
                }
            }
        }
        let share = north as f64 / inside as f64;
        // Cap above 30°: (1 − sin 30°)/2 = 0.25 of the sphere.
        assert!((share - 0.25).abs() < 0.005, "{share}");
    }

    #[test]
    fn figures_contour_of_a_cap() {
        let grid = AzElGridSpec {
            n_az: 72,
            n_el: 36,
            az_start_deg: -180.0,
        };
        let field: Vec<f64> = (0..grid.len())
            .map(|i| grid.centre(i / grid.n_az, i % grid.n_az).1)
            .collect();
        let segs = contour_segments(&grid, &field, 40.0);
        assert_eq!(segs.len(), 72);
        for ((_, e0), (_, e1)) in segs {
            assert!((e0 - 40.0).abs() < 1e-9 && (e1 - 40.0).abs() < 1e-9);
        }
    }
}
