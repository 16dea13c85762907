//! Rendered views of triangle surfaces: curvature distribution (thesis Fig. 4.2) and the
//! fitted shapes over the cycle (Fig. 4.4).
//!
//! Orthographic camera looking at the surface from direction
//! d = (cos e cos a, cos e sin a, sin e); screen right r = ẑ × d / |ẑ × d| = (−sin a, cos a, 0),
//! screen up u = d × r, depth = p·d (larger is nearer). PNG: z-buffer with Gouraud
//! interpolation of per-vertex colours; SVG: painter's algorithm (far to near) with one
//! flat colour per triangle. Both are shaded two-sided Lambert, 0.35 + 0.65 |n·d|.

use super::charts::{draw_bars, histogram, histogram_chart};
use super::colour::{shade, viridis};
use super::data::{CurvatureData, ShapesData, SurfaceMesh, View};
use super::{check_len, colour_bar, label_font, render, title_font, Figure, FigureFiles};
use anyhow::{anyhow, Result};
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Orthographic camera.
#[derive(Clone, Copy, Debug)]
struct Camera {
    d: Vector3<f64>,
    r: Vector3<f64>,
    u: Vector3<f64>,
}

impl Camera {
    fn new(view: View) -> Self {
        let (a, e) = (
            view.azimuth_deg.to_radians(),
            view.elevation_deg.to_radians(),
        );
        let d = Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
        let r = Vector3::new(-a.sin(), a.cos(), 0.0);
        let u = d.cross(&r);
        Camera { d, r, u }
    }
    /// (screen x, screen y, depth) in model units.
    fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let p = Vector3::from(p);
        (p.dot(&self.r), p.dot(&self.u), p.dot(&self.d))
    }
}

/// Screen placement: model-unit screen coordinates → pixels.
#[derive(Clone, Copy, Debug)]
struct Placement {
    cx: f64,
    cy: f64,
    mx: f64,
    my: f64,
    s: f64,
}

impl Placement {
    /// Fits the screen-space box `(x0, x1, y0, y1)` into a `w`×`h` area with a margin.
    fn fit(bbox: (f64, f64, f64, f64), w: f64, h: f64, y_off: f64, margin: f64) -> Self {
        let (x0, x1, y0, y1) = bbox;
        let bw = (x1 - x0).max(1e-300);
        let bh = (y1 - y0).max(1e-300);
        let s = ((w - 2.0 * margin) / bw).min((h - y_off - 2.0 * margin) / bh);
        Placement {
            cx: w / 2.0,
            cy: y_off + (h - y_off) / 2.0,
            mx: (x0 + x1) / 2.0,
            my: (y0 + y1) / 2.0,
            s,
        }
    }
    fn px(&self, sx: f64, sy: f64) -> (f64, f64) {
        (
            self.cx + (sx - self.mx) * self.s,
            self.cy - (sy - self.my) * self.s,
        )
    }
}

fn screen_bbox(cam: &Camera, vertex_sets: &[&[[f64; 3]]]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for set in vertex_sets {
        for &p in set.iter() {
            let (x, y, _) = cam.project(p);
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    if !b.0.is_finite() {
        (0.0, 1.0, 0.0, 1.0)
    } else {
        b
    }
}

fn check_mesh(vertices: &[[f64; 3]], triangles: &[[usize; 3]], what: &str) -> Result<()> {
    let n = vertices.len();
    if let Some((t, tri)) = triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i >= n))
    {
        return Err(anyhow!(
            "{what} triangle {t} = {tri:?}: vertex index out of range (0..{n})"
        ));
    }
    if vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(anyhow!("{what} vertices: expected finite coordinates"));
    }
    Ok(())
}

/// Draws a surface into `area`. `colour` gives each vertex's base colour.
#[allow(clippy::too_many_arguments)]
fn draw_surface<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    cam: &Camera,
    place: &Placement,
    vertices: &[[f64; 3]],
    triangles: &[[usize; 3]],
    colour: &dyn Fn(usize) -> RGBColor,
    vector: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let proj: Vec<(f64, f64, f64)> = vertices
        .iter()
        .map(|&p| {
            let (x, y, z) = cam.project(p);
            let (px, py) = place.px(x, y);
            (px, py, z)
        })
        .collect();
    let shade_of = |t: &[usize; 3]| {
        let [a, b, c] = t.map(|i| Vector3::from(vertices[i]));
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len > 0.0 {
            0.35 + 0.65 * (n.dot(&cam.d) / len).abs()
        } else {
            0.35
        }
    };
    if vector && triangles.len() <= super::SVG_POLYGON_LIMIT {
        let mut order: Vec<(f64, usize)> = triangles
            .iter()
            .enumerate()
            .map(|(k, t)| ((proj[t[0]].2 + proj[t[1]].2 + proj[t[2]].2) / 3.0, k))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (_, k) in order {
            let t = &triangles[k];
            let cs: Vec<RGBColor> = t.iter().map(|&i| colour(i)).collect();
            let mean = |f: fn(&RGBColor) -> u8| {
                (cs.iter().map(|c| f(c) as f64).sum::<f64>() / 3.0).round() as u8
            };
            let c = shade(
                RGBColor(mean(|c| c.0), mean(|c| c.1), mean(|c| c.2)),
                shade_of(t),
            );
            let pts: Vec<(i32, i32)> = t
                .iter()
                .map(|&i| (proj[i].0.round() as i32, proj[i].1.round() as i32))
                .collect();
            area.draw(&Polygon::new(pts, c.filled()))?;
        }
        return Ok(());
    }
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as usize, h as usize);
    let mut zbuf = vec![f64::NEG_INFINITY; w * h];
    let mut img: Vec<Option<RGBColor>> = vec![None; w * h];
    for t in triangles {
        let [a, b, c] = [proj[t[0]], proj[t[1]], proj[t[2]]];
        let area2 = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
        if area2.abs() < 1e-12 {
            continue;
        }
        let s = shade_of(t);
        let cols = [colour(t[0]), colour(t[1]), colour(t[2])];
        let xmin = a.0.min(b.0).min(c.0).floor().max(0.0) as usize;
        let xmax = (a.0.max(b.0).max(c.0).ceil() as isize).min(w as isize - 1);
        let ymin = a.1.min(b.1).min(c.1).floor().max(0.0) as usize;
        let ymax = (a.1.max(b.1).max(c.1).ceil() as isize).min(h as isize - 1);
        if xmax < 0 || ymax < 0 {
            continue;
        }
        for py in ymin..=ymax as usize {
            for px in xmin..=xmax as usize {
                let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
                let w0 = ((b.0 - x) * (c.1 - y) - (c.0 - x) * (b.1 - y)) / area2;
                let w1 = ((c.0 - x) * (a.1 - y) - (a.0 - x) * (c.1 - y)) / area2;
                let w2 = 1.0 - w0 - w1;
                if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                    continue;
                }
                let z = w0 * a.2 + w1 * b.2 + w2 * c.2;
                let k = py * w + px;
                if z > zbuf[k] {
                    zbuf[k] = z;
                    let mix = |f: fn(&RGBColor) -> u8| {
                        (w0 * f(&cols[0]) as f64
                            + w1 * f(&cols[1]) as f64
                            + w2 * f(&cols[2]) as f64)
                            .clamp(0.0, 255.0) as u8
                    };
                    img[k] = Some(shade(RGBColor(mix(|c| c.0), mix(|c| c.1), mix(|c| c.2)), s));
                }
            }
        }
    }
    if vector {
        return super::embed_raster(area, &img);
    }
    for (k, c) in img.iter().enumerate() {
        if let Some(c) = c {
            area.draw_pixel(((k % w) as i32, (k / w) as i32), c)?;
        }
    }
    Ok(())
}

/// `q`-quantile of the finite values (nearest rank).
fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    Some(v[i])
}

impl Figure for CurvatureData {
    fn size(&self) -> (u32, u32) {
        (1200, 540)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        check_mesh(&self.surface.vertices, &self.surface.triangles, "surface")?;
        check_len("curvature", &self.curvature, self.surface.vertices.len())?;
        // Displayed in 1/mm.
        let k_mm: Vec<f64> = self.curvature.iter().map(|k| k * 1e-3).collect();
        let lo = quantile(&k_mm, 0.0).ok_or_else(|| anyhow!("curvature: no finite value"))?;
        let hi = quantile(&k_mm, 1.0).unwrap_or(lo);
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        };
        let mean = k_mm.iter().filter(|v| v.is_finite()).sum::<f64>()
            / k_mm.iter().filter(|v| v.is_finite()).count().max(1) as f64;
        let title = self.title.clone().unwrap_or_else(|| {
            format!("Curvature distribution on the surface (mean {mean:.3} 1/mm)")
        });
        let root = root.titled(&title, title_font())?;
        let (w, _h) = root.dim_in_pixel();
        let (left, right) = root.split_horizontally(w as i32 / 2);

        let counts = histogram(&k_mm, lo, hi, self.bins.unwrap_or(40));
        let ymax = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut chart = histogram_chart(
            &left,
            None,
            lo..hi,
            ymax,
            "maximum principal curvature (1/mm)",
            "vertices",
        )?;
        draw_bars(
            &mut chart,
            &counts,
            lo,
            hi,
            RGBColor(30, 70, 220),
            "vertices",
        )?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(mean, 0.0), (mean, ymax)],
            RED.stroke_width(2),
        )))?;

        // Colour scale from the 2nd to 98th percentile so a few extreme vertices do not wash it out.
        let clo = quantile(&k_mm, 0.02).unwrap_or(lo);
        let chi = quantile(&k_mm, 0.98).unwrap_or(hi);
        let (clo, chi) = if chi > clo { (clo, chi) } else { (lo, hi) };
        let (rw, _) = right.dim_in_pixel();
        let (view_area, bar_area) = right.split_horizontally(rw as i32 - 110);
        let cam = Camera::new(self.view.unwrap_or_default());
        let (vw, vh) = view_area.dim_in_pixel();
        let place = Placement::fit(
            screen_bbox(&cam, &[&self.surface.vertices]),
            vw as f64,
            vh as f64,
            0.0,
            20.0,
        );
        let colour = |i: usize| viridis((k_mm[i] - clo) / (chi - clo));
        draw_surface(
            &view_area,
            &cam,
            &place,
            &self.surface.vertices,
            &self.surface.triangles,
            &colour,
            vector,
        )?;
        colour_bar(&bar_area, clo, chi, "1/mm", viridis)?;
        Ok(())
    }
}

/// Curvature histogram and the surface coloured by curvature (thesis Fig. 4.2).
pub fn curvature_figure(data: &CurvatureData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

impl ShapesData {
    fn columns(&self) -> usize {
        self.columns
            .unwrap_or(self.instants.len().min(5))
            .clamp(1, self.instants.len().max(1))
    }
}

impl Figure for ShapesData {
    fn size(&self) -> (u32, u32) {
        let cols = self.columns() as u32;
        let rows = self.instants.len().max(1).div_ceil(cols as usize) as u32;
        (cols * 300, rows * 320 + 40)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        if self.instants.is_empty() {
            return Err(anyhow!("instants: expected at least one shape"));
        }
        for s in &self.instants {
            check_mesh(
                &s.vertices,
                &self.triangles,
                &format!("instant '{}'", s.label),
            )?;
        }
        let title = self
            .title
            .clone()
            .unwrap_or_else(|| "Fitted shapes over the cycle".into());
        let root = root.titled(&title, title_font())?;
        let cols = self.columns();
        let rows = self.instants.len().div_ceil(cols);
        let cells = root.split_evenly((rows, cols));
        let cam = Camera::new(self.view.unwrap_or_default());
        let sets: Vec<&[[f64; 3]]> = self
            .instants
            .iter()
            .map(|s| s.vertices.as_slice())
            .collect();
        // One scale for all panels, each centred on its own shape.
        let (cw, ch) = cells[0].dim_in_pixel();
        let shared = Placement::fit(screen_bbox(&cam, &sets), cw as f64, ch as f64, 24.0, 12.0);
        let skin = RGBColor(215, 175, 150);
        for (s, area) in self.instants.iter().zip(cells.iter()) {
            let own = Placement::fit(
                screen_bbox(&cam, &[&s.vertices]),
                cw as f64,
                ch as f64,
                24.0,
                12.0,
            );
            let place = Placement { s: shared.s, ..own };
            draw_surface(
                area,
                &cam,
                &place,
                &s.vertices,
                &self.triangles,
                &|_| skin,
                vector,
            )?;
            area.draw(&Text::new(
                s.label.clone(),
                (cw as i32 / 2, 4),
                label_font(16).pos(Pos::new(HPos::Center, VPos::Top)),
            ))?;
        }
        Ok(())
    }
}

/// Fitted shapes over the cycle, one rendered panel per instant (thesis Fig. 4.4).
pub fn shapes_cycle(data: &ShapesData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

/// A synthetic test surface: a bent, ridged sheet (an "ear-like" cone cut), `n`×`n` quads.
pub fn demo_surface(n: usize, bend: f64) -> SurfaceMesh {
    let n = n.max(2);
    let mut vertices = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let u = i as f64 / n as f64 - 0.5;
            let v = j as f64 / n as f64;
            let width = 0.012 * (1.0 - 0.7 * v);
            let ang = u * 2.4;
            let x = width * ang.cos() * 0.5 + 0.002 * (12.0 * u).sin() * v + bend * v * v * 0.01;
            let y = width * ang.sin();
            let z = 0.02 * v;
            vertices.push([x, y, z]);
        }
    }
    let mut triangles = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            triangles.push([a, a + 1, a + n + 2]);
            triangles.push([a, a + n + 2, a + n + 1]);
        }
    }
    SurfaceMesh {
        vertices,
        triangles,
    }
}
