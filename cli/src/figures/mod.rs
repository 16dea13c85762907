//! Figures of issue 7 (plotters; PNG and SVG) and the HTML report.
//!
//! Each figure is a function over a plain data struct of [`data`] that writes
//! `PREFIX.png` and `PREFIX.svg` atomically (temporary file + rename) and returns both
//! paths. Text uses DejaVu Sans, compiled into the binary (`cli/assets/DejaVuSans.ttf`,
//! Bitstream Vera licence, see `cli/assets/DejaVuSans-LICENSE.txt`) and registered with
//! plotters' `ab_glyph` font table, so labels render without any system font.
//!
//! PNG rasters (beampattern maps, surfaces) are drawn per pixel (inverse projection,
//! z-buffer); the SVG variants of the same panels use polygons (one per grid cell,
//! painter's algorithm for triangles), so both files show the same picture.

#![allow(dead_code)] // the demo pipeline calls only some figures so far

pub mod charts;
pub mod colour;
pub mod data;
pub mod map;
pub mod raster;
pub mod report;
#[cfg(test)]
mod tests;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

#[allow(unused_imports)]
pub use charts::{ecdf_panels, noise_rule, overlap_histograms, sensitivity_cycle, theta_selection};
#[allow(unused_imports)]
pub use data::*;
#[allow(unused_imports)]
pub use map::{beampattern_map, contour_panels, hammer, hammer_inverse};
#[allow(unused_imports)]
pub use raster::{curvature_figure, shapes_cycle};
#[allow(unused_imports)]
pub use report::{write_page, write_report, CyclePage, FigureRef, InstantRow};

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the bundled font under every family name plotters asks for.
pub fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            for style in [FontStyle::Normal, FontStyle::Bold] {
                // The font is compiled in and known to parse; a failure here is a build error.
                let _ = plotters::style::register_font(family, style, FONT);
            }
        }
    });
}

/// The two files a figure writes.
#[derive(Clone, Debug, PartialEq)]
pub struct FigureFiles {
    pub png: PathBuf,
    pub svg: PathBuf,
}

/// A figure drawable on any plotters backend. `vector` is true for SVG (polygons instead
/// of per-pixel rasters).
pub(crate) trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// `PREFIX` + `.ext` (the prefix's own dots are kept: `out/map.60kHz` → `out/map.60kHz.png`).
pub fn with_ext(prefix: &Path, ext: &str) -> PathBuf {
    let mut s = prefix.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Renders `fig` to `PREFIX.png` and `PREFIX.svg`, each atomically.
pub(crate) fn render<F: Figure>(fig: &F, prefix: &Path) -> Result<FigureFiles> {
    ensure_font();
    let (w, h) = fig.size();
    let png_path = with_ext(prefix, "png");
    let svg_path = with_ext(prefix, "svg");

    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root, false)?;
        root.present()?;
    }
    let png_bytes = encode_png(&rgb, w, h)?;
    crate::output::write_bytes_atomic(&png_path, &png_bytes)?;

    RASTERS.with(|r| r.borrow_mut().clear());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root, true)?;
        root.present()?;
    }
    let svg = insert_rasters(&seal_polygons(&svg))?;
    crate::output::write_bytes_atomic(&svg_path, svg.as_bytes())?;
    Ok(FigureFiles {
        png: png_path,
        svg: svg_path,
    })
}

/// Above this many polygons (map cells, triangles) an SVG panel embeds its raster as a
/// PNG `<image>` instead, so SVG files stay small for fine grids and dense meshes.
pub(crate) const SVG_POLYGON_LIMIT: usize = 20_000;

/// One raster waiting to be put into the SVG: absolute position, size, PNG bytes.
struct PendingRaster {
    x: i32,
    y: i32,
    w: u32,
    h: u32,
    png: Vec<u8>,
}

thread_local! {
    static RASTERS: std::cell::RefCell<Vec<PendingRaster>> = const { std::cell::RefCell::new(Vec::new()) };
}

const RASTER_TOKEN: &str = "@@pinna-raster-";

/// Places an RGBA raster (`None` = transparent) of the size of `area` at its top left.
/// On the SVG backend it becomes an embedded PNG `<image>` (via a placeholder text
/// element replaced after drawing); call it only in vector mode.
pub(crate) fn embed_raster<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    img: &[Option<RGBColor>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let (x, y) = area.get_base_pixel();
    let mut rgba = Vec::with_capacity(img.len() * 4);
    for c in img {
        match c {
            Some(c) => rgba.extend_from_slice(&[c.0, c.1, c.2, 255]),
            None => rgba.extend_from_slice(&[255, 255, 255, 0]),
        }
    }
    let png = encode_png_with(&rgba, w, h, png::ColorType::Rgba)?;
    let k = RASTERS.with(|r| {
        let mut r = r.borrow_mut();
        r.push(PendingRaster { x, y, w, h, png });
        r.len() - 1
    });
    area.draw(&Text::new(
        format!("{RASTER_TOKEN}{k}@@"),
        (0, 0),
        label_font(10),
    ))?;
    Ok(())
}

/// Replaces each placeholder `<text …>@@pinna-raster-K@@</text>` by its `<image>`.
fn insert_rasters(svg: &str) -> Result<String> {
    use base64::Engine;
    let rasters = RASTERS.with(|r| std::mem::take(&mut *r.borrow_mut()));
    if rasters.is_empty() {
        return Ok(svg.to_string());
    }
    let mut out = svg.to_string();
    for (k, r) in rasters.iter().enumerate() {
        let token = format!("{RASTER_TOKEN}{k}@@");
        let at = out
            .find(&token)
            .ok_or_else(|| anyhow!("SVG raster placeholder {k} missing"))?;
        let start = out[..at]
            .rfind("<text")
            .ok_or_else(|| anyhow!("SVG raster placeholder {k} outside <text>"))?;
        let end = at
            + out[at..]
                .find("</text>")
                .ok_or_else(|| anyhow!("SVG raster placeholder {k} unterminated"))?
            + "</text>".len();
        let b64 = base64::engine::general_purpose::STANDARD.encode(&r.png);
        let image = format!(
            "<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" href=\"data:image/png;base64,{b64}\"/>",
            r.x, r.y, r.w, r.h
        );
        out.replace_range(start..end, &image);
    }
    Ok(out)
}

/// Gives every opaque filled polygon a 1-pixel stroke of its own colour, so adjacent
/// cells and triangles (integer pixel coordinates) show no anti-aliasing seams.
fn seal_polygons(svg: &str) -> String {
    const HEAD: &str = "<polygon opacity=\"1\" fill=\"";
    let mut out = String::with_capacity(svg.len() + svg.len() / 4);
    let mut rest = svg;
    while let Some(i) = rest.find(HEAD) {
        let after = &rest[i + HEAD.len()..];
        match after.find('"') {
            Some(j) => {
                let colour = &after[..j];
                out.push_str(&rest[..i + HEAD.len() + j + 1]);
                out.push_str(&format!(
                    " stroke=\"{colour}\" stroke-width=\"1\" stroke-linejoin=\"round\""
                ));
                rest = &after[j + 1..];
            }
            None => break,
        }
    }
    out.push_str(rest);
    out
}

/// 8-bit RGB PNG.
pub fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    encode_png_with(rgb, w, h, png::ColorType::Rgb)
}

fn encode_png_with(data: &[u8], w: u32, h: u32, colour: png::ColorType) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(colour);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().context("PNG header")?;
        writer.write_image_data(data).context("PNG data")?;
    }
    Ok(out)
}

/// Title font.
pub(crate) fn title_font() -> TextStyle<'static> {
    ("sans-serif", 22).into_font().into()
}

/// Label font of a given size.
pub(crate) fn label_font(size: u32) -> TextStyle<'static> {
    ("sans-serif", size).into_font().into()
}

/// Checks that `values` has `n` entries; `what` names the field.
pub(crate) fn check_len<T>(what: &str, values: &[T], n: usize) -> Result<()> {
    if values.len() != n {
        return Err(anyhow!("{what}: {} values, expected {n}", values.len()));
    }
    Ok(())
}

/// Draws a vertical colour bar in `area` for values lo..hi with `ticks` labels.
pub(crate) fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lo: f64,
    hi: f64,
    label: &str,
    cmap: fn(f64) -> RGBColor,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let top = 30;
    let bottom = h - 30;
    let x0 = 8;
    let x1 = (x0 + 18).min(w);
    let steps = 64;
    for i in 0..steps {
        let t0 = i as f64 / steps as f64;
        let t1 = (i + 1) as f64 / steps as f64;
        let y0 = bottom - ((bottom - top) as f64 * t1).round() as i32;
        let y1 = bottom - ((bottom - top) as f64 * t0).round() as i32;
        area.draw(&Rectangle::new(
            [(x0, y0), (x1, y1)],
            cmap((t0 + t1) / 2.0).filled(),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))?;
    let font = label_font(14);
    for k in 0..=4 {
        let t = k as f64 / 4.0;
        let v = lo + (hi - lo) * t;
        let y = bottom - ((bottom - top) as f64 * t).round() as i32;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 4, y)], BLACK))?;
        area.draw(&Text::new(
            format_tick_in(v, lo.abs().max(hi.abs())),
            (x1 + 6, y),
            font.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
        ))?;
    }
    area.draw(&Text::new(
        label.to_string(),
        (x0, top - 18),
        label_font(14),
    ))?;
    Ok(())
}

/// Tick text for `v` on an axis whose largest magnitude is `scale`: one notation for all
/// ticks of the axis (scientific when `scale` is outside 1e-2..1e4).
pub(crate) fn format_tick_in(v: f64, scale: f64) -> String {
    if scale != 0.0 && !(1e-2..1e4).contains(&scale) {
        return format!("{v:.2e}");
    }
    let v = v + 0.0; // no "-0.00"
    if scale >= 100.0 {
        format!("{v:.0}")
    } else if scale >= 10.0 {
        format!("{v:.1}")
    } else if scale >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// Short tick text: 3 significant digits, scientific outside 1e-2..1e4.
pub(crate) fn format_tick(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}
