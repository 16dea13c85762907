//! The self-contained `report.html` of a cycle and of a batch (issue 7, item 4).
//!
//! A cycle's page shows a [`CyclePage`]: the pipeline derives it from the cycle's
//! `summary.json` (`pipeline::summary::Summary::report_page`), and `pinna figure report`
//! reads it from a page file of its own (`{"page": CyclePage, "figures": [...]}`), whose
//! field names are a stable interface for scripts: `instants` = list of `{instant,
//! theta, rms_landmarks_m, mainlobe_sensitivity, sidelobe_sensitivity, mainlobe_overlap,
//! sidelobe_overlap}` (plus the optional `smoothness`), and `ks` = `{statistic, pvalue}`
//! (NaN/null when no test was run), with the optional `ks_sample`, the sentence saying
//! which shapes entered the test and how many. The report embeds every figure (PNG as
//! base64 data URI, SVG inline), so it opens offline with no external resource and no
//! JavaScript.

use super::data::Ks;
use anyhow::{anyhow, Context, Result};
use base64::Engine;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One instant of the cycle. Sensitivities and overlaps are means over the frequencies;
/// `None` (JSON `null`) where there is no value (e.g. no sidelobe).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InstantRow {
    pub instant: usize,
    pub theta: f64,
    pub rms_landmarks_m: f64,
    pub mainlobe_sensitivity: Option<f64>,
    pub sidelobe_sensitivity: Option<f64>,
    pub mainlobe_overlap: Option<f64>,
    pub sidelobe_overlap: Option<f64>,
    /// Normalised smoothness at the chosen θ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothness: Option<f64>,
}

/// Everything a cycle's `report.html` shows besides its figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CyclePage {
    pub instants: Vec<InstantRow>,
    /// Two-sample KS test of mainlobe vs sidelobe mean overlaps.
    pub ks: Ks,
    /// Which shapes entered the KS test and how many, or why there was none (shown with
    /// the test).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ks_sample: Option<String>,
    /// Further named statistics (e.g. mean overlaps, sample sizes), shown in the report.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub statistics: BTreeMap<String, f64>,
    /// Report title.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub title: Option<String>,
    /// Sentences the reader must see before the numbers (e.g. that the acoustic
    /// resolution is below the one validated on ear geometry), shown under the title.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// A figure file to embed, with its caption.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FigureRef {
    pub path: PathBuf,
    pub caption: String,
}

/// Writes `page` as pretty JSON to `path`, atomically. Deterministic bytes for equal input.
pub fn write_page(page: &CyclePage, path: &Path) -> Result<()> {
    let mut text = serde_json::to_string_pretty(page).context("serialising the report page")?;
    text.push('\n');
    crate::output::write_bytes_atomic(path, text.as_bytes())
}

/// Reads a page written by [`write_page`].
pub fn read_page(path: &Path) -> Result<CyclePage> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a report page", path.display()))
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => {
            let a = x.abs();
            if a != 0.0 && !(1e-3..1e4).contains(&a) {
                format!("{x:.digits$e}")
            } else {
                format!("{x:.digits$}")
            }
        }
        _ => "—".into(),
    }
}

/// The page's head, its `<h1>` title and the notes under it.
fn page_start(h: &mut String, title: &str, notes: &[String]) {
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{t}</title>\n<style>\n\
         body {{ font-family: sans-serif; margin: 2em auto; max-width: 1250px; color: #222; }}\n\
         table {{ border-collapse: collapse; margin: 1em 0; }}\n\
         th, td {{ border: 1px solid #bbb; padding: 0.3em 0.7em; text-align: right; }}\n\
         th {{ background: #eee; }}\n\
         figure {{ margin: 1.5em 0; }}\n\
         figure img, figure svg {{ max-width: 100%; height: auto; border: 1px solid #ddd; }}\n\
         figcaption {{ font-size: 0.95em; color: #444; margin-top: 0.3em; }}\n\
         </style>\n</head>\n<body>\n<h1>{t}</h1>\n",
        t = escape(title)
    );
    for (k, note) in notes.iter().enumerate() {
        let _ = writeln!(
            h,
            "<p class=\"note\" id=\"note-{}\"><strong>{}</strong></p>",
            k + 1,
            escape(note)
        );
    }
}

/// The report page as a string.
pub fn report_html(summary: &CyclePage, figures: &[FigureRef]) -> Result<String> {
    let title = summary
        .title
        .clone()
        .unwrap_or_else(|| "pinna cycle analysis".into());
    let mut h = String::new();
    page_start(&mut h, &title, &summary.notes);
    h.push_str("<h2>Per instant</h2>\n<table id=\"instants\">\n<thead><tr>");
    for col in [
        "instant",
        "θ",
        "landmark RMS (mm)",
        "smoothness",
        "mainlobe sensitivity",
        "sidelobe sensitivity",
        "mainlobe overlap",
        "sidelobe overlap",
    ] {
        let _ = write!(h, "<th>{}</th>", escape(col));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for r in &summary.instants {
        let _ = writeln!(
            h,
            "<tr id=\"instant-{i}\"><td>{i}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            num(Some(r.theta), 3),
            num(Some(r.rms_landmarks_m * 1e3), 4),
            num(r.smoothness, 3),
            num(r.mainlobe_sensitivity, 4),
            num(r.sidelobe_sensitivity, 4),
            num(r.mainlobe_overlap, 3),
            num(r.sidelobe_overlap, 3),
            i = r.instant,
        );
    }
    h.push_str("</tbody>\n</table>\n");

    h.push_str("<h2>Statistics</h2>\n<table id=\"statistics\">\n<tbody>\n");
    let _ = writeln!(
        h,
        "<tr><th>KS statistic D (mainlobe vs sidelobe overlap)</th><td>{}</td></tr>",
        num(Some(summary.ks.statistic), 4)
    );
    let _ = writeln!(
        h,
        "<tr><th>KS p-value</th><td>{}</td></tr>",
        num(Some(summary.ks.pvalue), 4)
    );
    if let Some(sample) = &summary.ks_sample {
        let _ = writeln!(
            h,
            "<tr id=\"ks-sample\"><th>KS sample</th><td style=\"text-align: left\">{}</td></tr>",
            escape(sample)
        );
    }
    for (k, v) in &summary.statistics {
        let _ = writeln!(
            h,
            "<tr><th>{}</th><td>{}</td></tr>",
            escape(k),
            num(Some(*v), 4)
        );
    }
    h.push_str("</tbody>\n</table>\n");

    page_end(&mut h, figures)?;
    Ok(h)
}

/// The figures (PNG as data URIs, SVG inline) with numbered captions, and the page's end.
fn page_end(h: &mut String, figures: &[FigureRef]) -> Result<()> {
    if !figures.is_empty() {
        h.push_str("<h2>Figures</h2>\n");
    }
    for (k, f) in figures.iter().enumerate() {
        let ext = f
            .path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let _ = writeln!(h, "<figure id=\"figure-{}\">", k + 1);
        match ext.as_str() {
            "png" => {
                let bytes = std::fs::read(&f.path)
                    .with_context(|| format!("reading figure {}", f.path.display()))?;
                let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                let _ = writeln!(
                    h,
                    "<img alt=\"{}\" src=\"data:image/png;base64,{b64}\">",
                    escape(&f.caption)
                );
            }
            "svg" => {
                let text = std::fs::read_to_string(&f.path)
                    .with_context(|| format!("reading figure {}", f.path.display()))?;
                let start = text
                    .find("<svg")
                    .ok_or_else(|| anyhow!("figure {}: no <svg> element", f.path.display()))?;
                h.push_str(&text[start..]);
                h.push('\n');
            }
            other => {
                return Err(anyhow!(
                    "figure {}: extension '{other}', expected png or svg",
                    f.path.display()
                ))
            }
        }
        let _ = writeln!(
            h,
            "<figcaption>Figure {}. {}</figcaption>\n</figure>",
            k + 1,
            escape(&f.caption)
        );
    }
    h.push_str("</body>\n</html>\n");
    Ok(())
}

/// Writes the self-contained report page to `path`, atomically.
pub fn write_report(summary: &CyclePage, figures: &[FigureRef], path: &Path) -> Result<()> {
    let html = report_html(summary, figures)?;
    crate::output::write_bytes_atomic(path, html.as_bytes())
}

/// One row of the batch report's table "Per individual and pooled".
#[derive(Clone, Debug, PartialEq)]
pub struct GroupRow {
    /// The individual's name, or "pooled".
    pub group: String,
    pub shapes: usize,
    /// Shapes with strong sidelobes.
    pub strong_sidelobe_shapes: usize,
    /// Shapes in the KS sample (each gives one mainlobe and one sidelobe overlap).
    pub ks_shapes: usize,
    pub mean_mainlobe_overlap: Option<f64>,
    pub mean_sidelobe_overlap: Option<f64>,
    /// The KS test of mainlobe vs sidelobe mean overlaps, or `None` (then `reason`).
    pub ks: Option<Ks>,
    pub reason: Option<String>,
}

/// One row of the batch report's table "Between individuals": an individual's mean
/// overlaps against those of all other individuals (KS sample shapes).
#[derive(Clone, Debug, PartialEq)]
pub struct BetweenRow {
    pub individual: String,
    pub shapes: usize,
    pub rest_shapes: usize,
    pub mainlobe: Option<Ks>,
    pub mainlobe_pvalue_bonferroni: Option<f64>,
    pub sidelobe: Option<Ks>,
    pub sidelobe_pvalue_bonferroni: Option<f64>,
    pub reason: Option<String>,
}

/// Everything the batch report page shows besides its figures.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchPage {
    pub title: String,
    /// Shown under the title (e.g. the acoustic resolution warning).
    pub notes: Vec<String>,
    /// Which shapes entered the pooled KS test, in words.
    pub ks_sample: String,
    pub groups: Vec<GroupRow>,
    /// How the between-individual comparison was made, in words.
    pub between_method: String,
    pub between: Vec<BetweenRow>,
    /// Each cycle's report: (label, link relative to the page).
    pub cycle_reports: Vec<(String, String)>,
}

/// An HTML table `id` with a header row and text cells (escaped), rows given ids.
fn table(h: &mut String, id: &str, columns: &[&str], rows: &[(String, Vec<String>)]) {
    let _ = write!(h, "<table id=\"{}\">\n<thead><tr>", escape(id));
    for c in columns {
        let _ = write!(h, "<th>{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for (row_id, cells) in rows {
        let _ = write!(h, "<tr id=\"{}\">", escape(row_id));
        for c in cells {
            let _ = write!(h, "<td>{}</td>", escape(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n</table>\n");
}

/// The batch report page (`batch_report.html` of `pinna batch collect --figures`) as a
/// string: per individual and pooled the KS test of mainlobe vs sidelobe overlaps, each
/// individual against the rest, links to the cycle reports, and the figures.
pub fn batch_report_html(page: &BatchPage, figures: &[FigureRef]) -> Result<String> {
    let mut h = String::new();
    page_start(&mut h, &page.title, &page.notes);
    let text = |v: &Option<String>| v.clone().unwrap_or_default();
    h.push_str("<h2>Per individual and pooled: mainlobe vs sidelobe overlap</h2>\n");
    let _ = writeln!(h, "<p id=\"ks-sample\">{}</p>", escape(&page.ks_sample));
    let rows: Vec<(String, Vec<String>)> = page
        .groups
        .iter()
        .map(|g| {
            (
                format!("group-{}", g.group),
                vec![
                    g.group.clone(),
                    g.shapes.to_string(),
                    g.strong_sidelobe_shapes.to_string(),
                    g.ks_shapes.to_string(),
                    num(g.mean_mainlobe_overlap, 3),
                    num(g.mean_sidelobe_overlap, 3),
                    num(g.ks.map(|k| k.statistic), 3),
                    num(g.ks.map(|k| k.pvalue), 4),
                    text(&g.reason),
                ],
            )
        })
        .collect();
    table(
        &mut h,
        "groups",
        &[
            "individual",
            "shapes",
            "strong sidelobes",
            "KS sample",
            "mean mainlobe overlap",
            "mean sidelobe overlap",
            "KS D",
            "KS p",
            "no test because",
        ],
        &rows,
    );
    h.push_str("<h2>Between individuals: each against the rest</h2>\n");
    let _ = writeln!(
        h,
        "<p id=\"between-method\">{}</p>",
        escape(&page.between_method)
    );
    let rows: Vec<(String, Vec<String>)> = page
        .between
        .iter()
        .map(|b| {
            (
                format!("between-{}", b.individual),
                vec![
                    b.individual.clone(),
                    b.shapes.to_string(),
                    b.rest_shapes.to_string(),
                    num(b.mainlobe.map(|k| k.statistic), 3),
                    num(b.mainlobe.map(|k| k.pvalue), 4),
                    num(b.mainlobe_pvalue_bonferroni, 4),
                    num(b.sidelobe.map(|k| k.statistic), 3),
                    num(b.sidelobe.map(|k| k.pvalue), 4),
                    num(b.sidelobe_pvalue_bonferroni, 4),
                    text(&b.reason),
                ],
            )
        })
        .collect();
    table(
        &mut h,
        "between",
        &[
            "individual",
            "its shapes",
            "the others' shapes",
            "mainlobe D",
            "mainlobe p",
            "mainlobe p (Bonferroni)",
            "sidelobe D",
            "sidelobe p",
            "sidelobe p (Bonferroni)",
            "no test because",
        ],
        &rows,
    );
    if !page.cycle_reports.is_empty() {
        h.push_str("<h2>Cycles</h2>\n<ul id=\"cycles\">\n");
        for (label, href) in &page.cycle_reports {
            let _ = writeln!(
                h,
                "<li><a href=\"{}\">{}</a></li>",
                escape(href),
                escape(label)
            );
        }
        h.push_str("</ul>\n");
    }
    page_end(&mut h, figures)?;
    Ok(h)
}

/// Writes the batch report page to `path`, atomically.
pub fn write_batch_report(page: &BatchPage, figures: &[FigureRef], path: &Path) -> Result<()> {
    let html = batch_report_html(page, figures)?;
    crate::output::write_bytes_atomic(path, html.as_bytes())
}
