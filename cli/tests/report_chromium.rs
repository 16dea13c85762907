//! Issue 7 must-show: the report page (`pinna figure report`) opens in headless Chromium
//! without console errors, and a screenshot of it is taken.
//!
//! The browser is driven over the DevTools pipe by `common::chromium` (what counts as
//! an error is listed there). A control page with a `console.error` and a missing image
//! must show both, so the check cannot pass vacuously.
//!
//! Without a browser the test is skipped with a message, unless PINNA_REQUIRE_CHROMIUM is
//! set, or CI is set and PINNA_SKIP_CHROMIUM is not 1: then it fails. The screenshot is
//! left under CARGO_TARGET_TMPDIR and its path printed.
#![cfg(unix)]

mod common;
use common::chromium::{browser, check_screenshot, open_page, HEIGHT, WIDTH};
use common::pinna;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn write_report(dir: &Path) -> PathBuf {
    let (na, ne) = (72, 36);
    let mut gain = Vec::new();
    for r in 0..ne {
        for c in 0..na {
            let az = -180.0 + (c as f64 + 0.5) * 360.0 / na as f64;
            let el = -90.0 + (r as f64 + 0.5) * 180.0 / ne as f64;
            let main = (-((az - 20.0_f64).powi(2) + (el - 10.0_f64).powi(2)) / 900.0).exp();
            let side = 0.2 * (-((az + 90.0_f64).powi(2) + el.powi(2)) / 400.0).exp();
            gain.push(10.0 * (main + side + 1e-3).log10());
        }
    }
    let mainlobe: Vec<bool> = gain.iter().map(|g| *g >= -3.0).collect();
    let sidelobe: Vec<bool> = gain.iter().map(|g| (-9.0..-6.0).contains(g)).collect();
    let map = json!({"grid": {"n_az": na, "n_el": ne}, "gain_db": gain, "mainlobe": mainlobe,
                     "sidelobe": sidelobe, "frequency_hz": 70000.0});
    let overlap = json!({"mainlobe": [0.9, 0.8, 0.85, 0.95], "sidelobe": [0.3, 0.5, 0.2],
                         "ks": {"statistic": 1.0, "pvalue": 0.028}});
    let mut figures = Vec::new();
    for (kind, data) in [("beampattern", map), ("overlap", overlap)] {
        let file = dir.join(format!("{kind}-data.json"));
        std::fs::write(&file, data.to_string()).unwrap();
        let out = pinna()
            .args(["figure", kind, "--data"])
            .arg(&file)
            .arg("--out")
            .arg(dir.join(kind))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "pinna figure {kind}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        figures.push(
            json!({"path": dir.join(format!("{kind}.png")), "caption": format!("{kind} (PNG)")}),
        );
        figures.push(
            json!({"path": dir.join(format!("{kind}.svg")), "caption": format!("{kind} (SVG)")}),
        );
    }
    let instants: Vec<Value> = (0..4)
        .map(|i| {
            json!({"instant": i, "theta": 1.5, "rms_landmarks_m": 1e-4 * (i + 1) as f64,
                   "mainlobe_sensitivity": 0.8, "sidelobe_sensitivity": if i == 2 { Value::Null } else { json!(0.3) },
                   "mainlobe_overlap": 0.9, "sidelobe_overlap": 0.4, "smoothness": 0.25})
        })
        .collect();
    let input = json!({"page": {"title": "pinna report (Chromium check)", "instants": instants,
                                   "ks": {"statistic": 1.0, "pvalue": 0.028},
                                   "statistics": {"mainlobe mean overlap": 0.875}},
                       "figures": figures});
    let file = dir.join("report-in.json");
    std::fs::write(&file, input.to_string()).unwrap();
    let out = pinna()
        .args(["figure", "report", "--data"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pinna figure report: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("report.html")
}

#[test]
fn report_opens_in_headless_chromium_without_console_errors() {
    let Some(browser) = browser("report_chromium") else {
        return;
    };
    let t0 = Instant::now();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_chromium");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    // Control: the same check must see a console.error and a missing image.
    let control = dir.join("control.html");
    std::fs::write(
        &control,
        "<!DOCTYPE html>\n<html><head><title>control</title></head><body><h1>control</h1>\n\
         <script>console.error(\"x\")</script>\n<img src=\"missing.png\" alt=\"missing\">\n\
         </body></html>\n",
    )
    .unwrap();
    let control_png = dir.join("control.png");
    let c = open_page(&browser, &control, &control_png);
    eprintln!("control page errors (expected): {:#?}", c.errors);
    assert!(
        c.errors
            .iter()
            .any(|e| e.contains("console.error") && e.contains('x')),
        "the check missed console.error(\"x\"): {:?}",
        c.errors
    );
    assert!(
        c.errors.iter().any(|e| e.contains("missing.png")),
        "the check missed the broken <img src=missing.png>: {:?}",
        c.errors
    );
    check_screenshot(&control_png, &c.screenshot, 1000);

    // The report.
    let html = write_report(&dir);
    let shot = dir.join("report.png");
    let r = open_page(&browser, &html, &shot);
    for n in &r.notes {
        eprintln!("report page note: {n}");
    }
    assert!(
        r.errors.is_empty(),
        "{} in Chromium: {:#?}",
        html.display(),
        r.errors
    );
    assert_eq!(r.dom["title"], "pinna report (Chromium check)", "{}", r.dom);
    assert_eq!(r.dom["rows"], 4, "instant rows: {}", r.dom);
    assert!(
        r.dom["images"].as_u64() >= Some(2),
        "PNG figures: {}",
        r.dom
    );
    assert!(r.dom["svgs"].as_u64() >= Some(2), "SVG figures: {}", r.dom);
    let differ = check_screenshot(&shot, &r.screenshot, 20_000);
    assert!(
        differ > (WIDTH * HEIGHT / 50) as usize,
        "{}: only {differ} pixels differ from the first (blank page?)",
        shot.display()
    );
    println!(
        "report screenshot: {} ({} bytes, {WIDTH}x{HEIGHT}, {}); Chromium {}; {:.1} s",
        shot.display(),
        r.screenshot.len(),
        r.dom,
        browser.display(),
        t0.elapsed().as_secs_f64()
    );
}
