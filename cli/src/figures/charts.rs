//! Line and histogram figures: θ selection (Fig. 4.3), total sensitivity over the cycle
//! (Fig. 6.6), mainlobe vs sidelobe overlap histograms with the KS result (Fig. 6.7),
//! empirical CDFs of two overlap samples per panel (the batch report).

use super::colour::blue_red_index;
use super::data::{
    EcdfPanelsData, NoiseRuleData, OverlapData, SensitivityData, ThetaSelectionData,
};
use super::{check_len, label_font, render, title_font, Figure, FigureFiles};
use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo <= hi).then_some((lo, hi))
}

/// Pads a range by 5 % each side (and opens a degenerate one).
fn pad(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 0.0 {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, hi + d)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
    }
}

/// The θ axis of the θ-sweep figures: validates the sweep (non-empty, all > 0) and
/// returns its range widened by a factor 1.3 each side on the log axis (2 for one value).
fn theta_axis(theta: &[f64]) -> Result<(f64, f64)> {
    if theta.is_empty() || theta.iter().any(|t| t.is_nan() || *t <= 0.0) {
        return Err(anyhow!("theta: expected at least one value, all > 0"));
    }
    let (lo, hi) = finite_range(theta.iter().copied()).unwrap_or((1.0, 10.0));
    Ok(if lo == hi {
        (lo / 2.0, hi * 2.0)
    } else {
        (lo / 1.3, hi * 1.3)
    })
}

/// The primary axes of a θ-sweep figure: log θ, linear y.
type ThetaChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<LogCoord<f64>, RangedCoordf64>>;

/// A θ-sweep figure's chart builder: titled, with room for the θ labels and a y axis.
fn theta_chart_builder<'a, 'b, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: String,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(title, title_font())
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70);
    builder
}

/// The mesh of a θ-sweep chart: θ in powers of ten below, `y_desc` on the left.
fn draw_theta_mesh<DB: DrawingBackend>(chart: &mut ThetaChart<'_, DB>, y_desc: &str) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_mesh()
        .x_desc("θ (log scale)")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(label_font(14))
        .axis_desc_style(label_font(16))
        .draw()?;
    Ok(())
}

/// A dashed straight line between two points of a chart.
type Dashes = DashedLineSeries<std::array::IntoIter<(f64, f64), 2>, i32>;

/// The grey of reference levels (the smoothness threshold, the stereo noise).
const LEVEL_GREY: RGBColor = RGBColor(90, 90, 90);

/// A reference level `y` across the θ range, grey dashes.
fn level_line(tlo: f64, thi: f64, y: f64) -> Dashes {
    DashedLineSeries::new([(tlo, y), (thi, y)], 8, 5, LEVEL_GREY.stroke_width(2))
}

/// The green of the chosen θ.
const CHOSEN_GREEN: RGBColor = RGBColor(0, 150, 60);

/// The chosen θ as a vertical line over [lo, hi], green dashes.
fn chosen_theta_line(theta: f64, lo: f64, hi: f64) -> Dashes {
    DashedLineSeries::new(
        [(theta, lo), (theta, hi)],
        4,
        4,
        CHOSEN_GREEN.stroke_width(2),
    )
}

/// The legend label of [`chosen_theta_line`].
fn chosen_theta_label(theta: f64) -> String {
    format!("chosen θ = {}", super::format_tick(theta))
}

/// A legend key: a horizontal stroke `length` pixels long.
fn line_key(length: i32, style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + length, y)], style)
}

/// The legend box of a chart at `position`: labels of `font_px`, on 85 % white, framed.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    font_px: u32,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .label_font(label_font(font_px))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// The landmark RMS (mm) of a θ sweep as blue squares, with its legend entry.
fn rms_squares<'a, DB: DrawingBackend + 'a>(
    chart: &mut ThetaChart<'a, DB>,
    theta: &[f64],
    rms_mm: &[f64],
    label: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let blue = RGBColor(30, 70, 200);
    chart
        .draw_series(
            theta
                .iter()
                .zip(rms_mm)
                .filter(|(_, r)| r.is_finite())
                .map(|(&t, &r)| {
                    EmptyElement::at((t, r))
                        + Rectangle::new([(-4, -4), (4, 4)], blue.stroke_width(2))
                }),
        )?
        .label(label)
        .legend(move |(x, y)| Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], blue));
    Ok(())
}

impl Figure for ThetaSelectionData {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        // one value per θ in each series
        for (what, values) in [
            ("rms_m", &self.rms_m),
            ("smoothness", &self.smoothness),
            ("fitted", &self.fitted),
        ] {
            check_len(what, values, self.theta.len())?;
        }
        let (tlo, thi) = theta_axis(&self.theta)?;
        let rms_mm: Vec<f64> = self.rms_m.iter().map(|r| r * 1e3).collect();
        let (rlo, rhi) = finite_range(rms_mm.iter().copied()).unwrap_or((0.0, 1.0));
        let (rlo, rhi) = pad(rlo.min(0.0), rhi);
        let (slo, shi) = finite_range(
            self.smoothness
                .iter()
                .chain(self.fitted.iter())
                .copied()
                .chain([self.threshold, 0.0, 1.0]),
        )
        .unwrap_or((0.0, 1.0));
        let (slo, shi) = pad(slo, shi);

        let title = self.title.clone().unwrap_or_else(|| {
            format!(
                "θ selection: chosen θ = {}",
                super::format_tick(self.chosen_theta)
            )
        });
        let mut chart = theta_chart_builder(root, title)
            .right_y_label_area_size(70)
            .build_cartesian_2d((tlo..thi).log_scale(), rlo..rhi)?
            .set_secondary_coord((tlo..thi).log_scale(), slo..shi);
        draw_theta_mesh(&mut chart, "landmark RMS (mm)")?;
        chart
            .configure_secondary_axes()
            .y_desc("normalised smoothness")
            .label_style(label_font(14))
            .axis_desc_style(label_font(16))
            .draw()?;

        rms_squares(&mut chart, &self.theta, &rms_mm, "RMS (squares)")?;
        chart
            .draw_secondary_series(
                self.theta
                    .iter()
                    .zip(&self.smoothness)
                    .filter(|(_, s)| s.is_finite())
                    .map(|(&t, &s)| Cross::new((t, s), 5, BLACK.stroke_width(2))),
            )?
            .label("smoothness (crosses)")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
        chart
            .draw_secondary_series(LineSeries::new(
                self.theta.iter().copied().zip(self.fitted.iter().copied()),
                RED.stroke_width(2),
            ))?
            .label("polynomial fit")
            .legend(line_key(20, RED.stroke_width(2)));
        chart
            .draw_secondary_series(level_line(tlo, thi, self.threshold))?
            .label(format!("threshold {:.2}", self.threshold))
            .legend(line_key(20, LEVEL_GREY.into()));
        chart
            .draw_secondary_series(chosen_theta_line(self.chosen_theta, slo, shi))?
            .label(chosen_theta_label(self.chosen_theta))
            .legend(line_key(20, CHOSEN_GREEN.stroke_width(2)));
        chart.draw_secondary_series(std::iter::once(Circle::new(
            (self.chosen_theta, self.threshold),
            7,
            CHOSEN_GREEN.filled(),
        )))?;
        draw_legend(&mut chart, SeriesLabelPosition::MiddleLeft, 14)
    }
}

impl Figure for NoiseRuleData {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let n = self.theta.len();
        check_len("rms_m", &self.rms_m, n)?;
        if !self.predicted_rms_m.is_empty() {
            check_len("predicted_rms_m", &self.predicted_rms_m, n)?;
        }
        if !(self.noise_rms_m.is_finite() && self.noise_rms_m > 0.0) {
            return Err(anyhow!(
                "noise_rms_m: expected a positive noise RMS in metres, got {}",
                self.noise_rms_m
            ));
        }
        let (tlo, thi) = theta_axis(&self.theta)?;
        let mm = |v: &[f64]| -> Vec<f64> { v.iter().map(|r| r * 1e3).collect() };
        let (rms_mm, predicted_mm) = (mm(&self.rms_m), mm(&self.predicted_rms_m));
        let noise_mm = self.noise_rms_m * 1e3;
        let (_, hi) =
            finite_range(rms_mm.iter().chain(&predicted_mm).copied()).unwrap_or((0.0, noise_mm));
        let (lo, hi) = pad(0.0, hi.max(noise_mm));
        let title = self.title.clone().unwrap_or_else(|| {
            format!(
                "θ by the {} rule: chosen θ = {}",
                self.rule,
                super::format_tick(self.chosen_theta)
            )
        });
        let mut chart =
            theta_chart_builder(root, title).build_cartesian_2d((tlo..thi).log_scale(), lo..hi)?;
        draw_theta_mesh(&mut chart, "RMS (mm)")?;
        rms_squares(
            &mut chart,
            &self.theta,
            &rms_mm,
            "RMS to the landmarks (squares)",
        )?;
        chart
            .draw_series(level_line(tlo, thi, noise_mm))?
            .label(format!("stereo noise RMS {noise_mm:.3} mm"))
            .legend(line_key(20, LEVEL_GREY.into()));
        if !predicted_mm.is_empty() {
            chart
                .draw_series(LineSeries::new(
                    self.theta.iter().copied().zip(predicted_mm.iter().copied()),
                    RED.stroke_width(2),
                ))?
                .label("estimated landmark prediction RMS")
                .legend(line_key(20, RED.stroke_width(2)));
        }
        chart
            .draw_series(chosen_theta_line(self.chosen_theta, lo, hi))?
            .label(chosen_theta_label(self.chosen_theta))
            .legend(line_key(20, CHOSEN_GREEN.stroke_width(2)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)
    }
}

/// Figure of a noise-model θ rule → `PREFIX.png`, `PREFIX.svg`.
pub fn noise_rule(data: &NoiseRuleData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

/// θ selection figure (thesis Fig. 4.3) → `PREFIX.png`, `PREFIX.svg`.
pub fn theta_selection(data: &ThetaSelectionData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

impl Figure for SensitivityData {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let n = self.instants.len();
        if n == 0 {
            return Err(anyhow!("instants: expected at least one instant"));
        }
        for s in &self.series {
            check_len(&format!("series '{}' mainlobe", s.label), &s.mainlobe, n)?;
            check_len(&format!("series '{}' sidelobe", s.label), &s.sidelobe, n)?;
        }
        let (xlo, xhi) = finite_range(self.instants.iter().copied()).unwrap_or((0.0, 1.0));
        let (xlo, xhi) = pad(xlo, xhi);
        let (ylo, yhi) = finite_range(
            self.series
                .iter()
                .flat_map(|s| s.mainlobe.iter().chain(&s.sidelobe))
                .filter_map(|v| *v),
        )
        .unwrap_or((0.0, 1.0));
        let (ylo, yhi) = pad(ylo.min(0.0), yhi);
        let title = self
            .title
            .clone()
            .unwrap_or_else(|| "Total sensitivity of mainlobe and sidelobes over the cycle".into());
        let root = root.titled(&title, title_font())?;
        let (w, _) = root.dim_in_pixel();
        let (plot_area, legend_area) = root.split_horizontally(w as i32 - 200);
        let integer_x = self.instants.iter().all(|x| x.fract() == 0.0);
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
        chart
            .configure_mesh()
            .x_labels(if integer_x { n.min(12) + 1 } else { 10 })
            .x_label_formatter(&|v| {
                if integer_x {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            })
            .x_desc("instant")
            .y_desc(
                self.unit
                    .clone()
                    .unwrap_or_else(|| "total sensitivity".into()),
            )
            .label_style(label_font(14))
            .axis_desc_style(label_font(16))
            .draw()?;
        let ns = self.series.len();
        for (k, s) in self.series.iter().enumerate() {
            let colour = if s.label.eq_ignore_ascii_case("mean") {
                BLACK
            } else {
                blue_red_index(k, ns)
            };
            let main: Vec<(f64, f64)> = self
                .instants
                .iter()
                .zip(&s.mainlobe)
                .filter_map(|(&x, y)| y.map(|y| (x, y)))
                .collect();
            let side: Vec<(f64, f64)> = self
                .instants
                .iter()
                .zip(&s.sidelobe)
                .filter_map(|(&x, y)| y.map(|y| (x, y)))
                .collect();
            chart.draw_series(LineSeries::new(main.clone(), colour.stroke_width(2)))?;
            let ly = 40 + 40 * k as i32;
            legend_area.draw(&PathElement::new(
                vec![(5, ly), (35, ly)],
                colour.stroke_width(2),
            ))?;
            legend_area.draw(&Circle::new((20, ly), 4, colour.filled()))?;
            legend_area.draw(&Text::new(
                format!("{} mainlobe", s.label),
                (42, ly - 7),
                label_font(13),
            ))?;
            legend_area.draw(&PathElement::new(
                vec![(5, ly + 17), (14, ly + 17)],
                colour.stroke_width(2),
            ))?;
            legend_area.draw(&PathElement::new(
                vec![(26, ly + 17), (35, ly + 17)],
                colour.stroke_width(2),
            ))?;
            legend_area.draw(&TriangleMarker::new((20, ly + 17), 5, colour.filled()))?;
            legend_area.draw(&Text::new(
                format!("{} sidelobes", s.label),
                (42, ly + 10),
                label_font(13),
            ))?;
            chart.draw_series(main.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
            chart.draw_series(DashedLineSeries::new(
                side.clone(),
                6,
                4,
                colour.stroke_width(2),
            ))?;
            chart.draw_series(
                side.iter()
                    .map(|&p| TriangleMarker::new(p, 5, colour.filled())),
            )?;
        }
        Ok(())
    }
}

/// Total sensitivity over the cycle (thesis Fig. 6.6) → `PREFIX.png`, `PREFIX.svg`.
pub fn sensitivity_cycle(data: &SensitivityData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

/// Counts of `values` in `bins` equal bins over [lo, hi] (the top edge is closed).
pub(crate) fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let mut counts = vec![0usize; bins.max(1)];
    let w = (hi - lo) / counts.len() as f64;
    for &v in values.iter().filter(|v| v.is_finite()) {
        if v < lo || v > hi || w <= 0.0 {
            continue;
        }
        let i = (((v - lo) / w) as usize).min(counts.len() - 1);
        counts[i] += 1;
    }
    counts
}

/// Draws histogram bars (counts over equal bins of [lo, hi]) in a chart.
pub(crate) fn draw_bars<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    counts: &[usize],
    lo: f64,
    hi: f64,
    colour: RGBColor,
    label: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let w = (hi - lo) / counts.len().max(1) as f64;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = lo + i as f64 * w;
            Rectangle::new([(x0, 0.0), (x0 + w, c as f64)], colour.mix(0.5).filled())
        }))?
        .label(label.to_string())
        .legend(move |(x, y)| {
            Rectangle::new([(x + 4, y - 5), (x + 16, y + 5)], colour.mix(0.5).filled())
        });
    chart.draw_series(
        counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| {
                let x0 = lo + i as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w, c as f64)], colour.stroke_width(1))
            }),
    )?;
    Ok(())
}

/// A histogram's chart in `area` with its axes drawn: x over `x`, whole counts from 0 to
/// `ymax`; captioned (title font) when `caption` is given.
pub(crate) fn histogram_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<String>,
    x: std::ops::Range<f64>,
    ymax: f64,
    x_desc: &str,
    y_desc: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>>
where
    DB::ErrorType: 'static,
{
    let mut builder = ChartBuilder::on(area);
    if let Some(caption) = caption {
        builder.caption(caption, title_font());
    }
    let mut chart = builder
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x, 0.0..ymax)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(label_font(14))
        .axis_desc_style(label_font(16))
        .draw()?;
    Ok(chart)
}

impl Figure for OverlapData {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let bins = self.bins.unwrap_or(20).max(1);
        let main = histogram(&self.mainlobe, 0.0, 1.0, bins);
        let side = histogram(&self.sidelobe, 0.0, 1.0, bins);
        let ymax = main.iter().chain(&side).copied().max().unwrap_or(0).max(1) as f64 * 1.15;
        let title = self.title.clone().unwrap_or_else(|| {
            format!(
                "Mean overlap, mainlobe vs sidelobes: KS D = {:.3}, p = {:.3e}",
                self.ks.statistic, self.ks.pvalue
            )
        });
        let mut chart = histogram_chart(
            root,
            Some(title),
            0.0..1.0,
            ymax,
            "mean beam overlap of adjacent frequencies",
            "count",
        )?;
        draw_bars(
            &mut chart,
            &main,
            0.0,
            1.0,
            RGBColor(30, 70, 220),
            &format!("mainlobe (n = {})", self.mainlobe.len()),
        )?;
        draw_bars(
            &mut chart,
            &side,
            0.0,
            1.0,
            RGBColor(220, 30, 30),
            &format!("sidelobes (n = {})", self.sidelobe.len()),
        )?;
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14)
    }
}

/// Overlap histograms with the KS result in the title (thesis Fig. 6.7).
pub fn overlap_histograms(data: &OverlapData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}

impl EcdfPanelsData {
    fn columns(&self) -> usize {
        self.columns.unwrap_or(3).clamp(1, self.panels.len().max(1))
    }
}

/// The step path of an ECDF over [0, 1] (`lobes::stats::ecdf`): 0 left of the smallest
/// value, 1 from the largest on.
fn ecdf_path(values: &[f64]) -> Result<Vec<(f64, f64)>> {
    let steps = lobes::stats::ecdf(values)?;
    let mut path = vec![(0.0, 0.0)];
    let mut f = 0.0;
    for (x, fx) in steps {
        path.push((x, f));
        path.push((x, fx));
        f = fx;
    }
    path.push((1.0, f));
    Ok(path)
}

impl Figure for EcdfPanelsData {
    fn size(&self) -> (u32, u32) {
        let cols = self.columns() as u32;
        let rows = self.panels.len().max(1).div_ceil(cols as usize) as u32;
        ((cols * 430).max(640), rows * 330 + 50)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, _vector: bool) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        if self.panels.is_empty() {
            return Err(anyhow!("panels: expected at least one panel"));
        }
        let title = self
            .title
            .clone()
            .unwrap_or_else(|| "Empirical CDFs of the mean beam overlap".into());
        let root = root.titled(&title, title_font())?;
        let cols = self.columns();
        let rows = self.panels.len().div_ceil(cols);
        let cells = root.split_evenly((rows, cols));
        let x_label = self
            .x_label
            .clone()
            .unwrap_or_else(|| "mean beam overlap of adjacent frequencies".into());
        for (p, area) in self.panels.iter().zip(cells.iter()) {
            let caption = match p.ks {
                Some(k) => format!(
                    "{}: D = {:.3}, p = {}",
                    p.label,
                    k.statistic,
                    super::format_tick(k.pvalue)
                ),
                None => format!("{}: no KS test", p.label),
            };
            let mut chart = ChartBuilder::on(area)
                .caption(caption, label_font(16))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(45)
                .build_cartesian_2d(0.0..1.0, 0.0..1.05)?;
            chart
                .configure_mesh()
                .x_labels(6)
                .y_labels(6)
                .x_desc(x_label.clone())
                .y_desc("share ≤ x")
                .label_style(label_font(12))
                .axis_desc_style(label_font(13))
                .draw()?;
            for (k, s) in [&p.first, &p.second].into_iter().enumerate() {
                let colour = if k == 0 {
                    RGBColor(30, 70, 220)
                } else {
                    RGBColor(220, 30, 30)
                };
                let series = if s.values.is_empty() {
                    // an empty sample has no curve, only its legend entry
                    chart.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                } else {
                    let path = ecdf_path(&s.values)
                        .map_err(|e| anyhow!("panel '{}' series '{}': {e}", p.label, s.label))?;
                    if k == 0 {
                        chart.draw_series(LineSeries::new(path, colour.stroke_width(2)))?
                    } else {
                        chart.draw_series(DashedLineSeries::new(
                            path,
                            7,
                            4,
                            colour.stroke_width(2),
                        ))?
                    }
                };
                series
                    .label(format!("{} (n = {})", s.label, s.values.len()))
                    .legend(line_key(16, colour.stroke_width(2)));
            }
            // lower right: an ECDF of overlaps is near 1 there
            draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 12)?;
        }
        Ok(())
    }
}

/// Empirical CDFs of two overlap samples per panel with their KS result (the batch
/// report) → `PREFIX.png`, `PREFIX.svg`.
pub fn ecdf_panels(data: &EcdfPanelsData, prefix: &Path) -> Result<FigureFiles> {
    render(data, prefix)
}
