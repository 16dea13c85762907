//! Issue 7 must-show: the report page (`pinna figure report`) opens in headless Chromium
//! without console errors, and a screenshot of it is taken.
//!
//! Chromium is driven over the DevTools protocol on `--remote-debugging-pipe` (fd 3 in,
//! fd 4 out, NUL-terminated JSON), because its stderr log (`--enable-logging=stderr`)
//! neither shows a console message's level nor reports a resource that failed to load.
//! Counted as errors: `console.error`/`console.assert`, uncaught exceptions, `error`
//! entries of the Log domain (e.g. "Failed to load resource"), failed network loads, a
//! failed navigation, and images that did not decode. A control page with a
//! `console.error` and a missing image must show both, so the check cannot pass vacuously.
//!
//! Needs `chromium`, `chromium-browser` or `google-chrome` on PATH (scripts/setup.sh
//! installs Debian's `chromium`). Without one the test is skipped with a message, unless
//! PINNA_REQUIRE_CHROMIUM is set, or CI is set and PINNA_SKIP_CHROMIUM is not 1: then it
//! fails. The screenshot is left under CARGO_TARGET_TMPDIR and its path printed.
#![cfg(unix)]

mod common;
use common::{find_on_path, pinna};

use base64::Engine;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BROWSERS: &[&str] = &["chromium", "chromium-browser", "google-chrome"];
const WIDTH: u32 = 1280;
const HEIGHT: u32 = 2000;
/// Per page: launch, load, screenshot and close.
const PAGE_TIMEOUT: Duration = Duration::from_secs(40);

fn env_set(name: &str) -> bool {
    std::env::var_os(name).is_some_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// The browser, or `None` (skip) where it is absent and not required.
fn browser() -> Option<PathBuf> {
    if let Some(p) = find_on_path(BROWSERS) {
        return Some(p);
    }
    let skip = std::env::var("PINNA_SKIP_CHROMIUM").is_ok_and(|v| v == "1");
    if env_set("PINNA_REQUIRE_CHROMIUM") || (env_set("CI") && !skip) {
        panic!(
            "none of {BROWSERS:?} on PATH, but CI or PINNA_REQUIRE_CHROMIUM is set \
             (scripts/setup.sh installs Debian's chromium)"
        );
    }
    eprintln!(
        "SKIPPED report_chromium: none of {BROWSERS:?} on PATH (scripts/setup.sh installs it)"
    );
    None
}

unsafe extern "C" {
    fn dup(fd: i32) -> i32;
    fn dup2(old: i32, new: i32) -> i32;
    fn fcntl(fd: i32, cmd: i32, ...) -> i32;
}
const F_SETFD: i32 = 2;

/// In the child between fork and exec: makes `from` the descriptor `to`, open across exec.
fn place_fd(from: i32, to: i32) -> std::io::Result<()> {
    // SAFETY: plain descriptor syscalls, async-signal-safe.
    let rc = unsafe {
        if from == to {
            fcntl(to, F_SETFD, 0)
        } else {
            dup2(from, to)
        }
    };
    if rc < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// One headless Chromium, spoken to over the DevTools pipe.
struct Cdp {
    child: Child,
    to: Option<std::io::PipeWriter>,
    from: mpsc::Receiver<Value>,
    next_id: u64,
    events: Vec<Value>,
    deadline: Instant,
    stderr_path: PathBuf,
}

impl Cdp {
    fn launch(browser: &Path, work: &Path) -> Cdp {
        let profile = work.join("profile");
        let stderr_path = work.join("chromium-stderr.log");
        let stderr = std::fs::File::create(&stderr_path).unwrap();
        let (cmd_r, cmd_w) = std::io::pipe().unwrap();
        let (resp_r, resp_w) = std::io::pipe().unwrap();
        let (a, b) = (cmd_r.as_raw_fd(), resp_w.as_raw_fd());
        let mut cmd = Command::new(browser);
        cmd.args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--no-default-browser-check",
            "--hide-scrollbars",
            "--remote-debugging-pipe",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--window-size={WIDTH},{HEIGHT}"))
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("about:blank")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr);
        // SAFETY: the closure only calls dup/dup2/fcntl.
        unsafe {
            cmd.pre_exec(move || {
                let mut b = b;
                if b == 3 {
                    b = dup(b);
                    if b < 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                place_fd(a, 3)?;
                place_fd(b, 4)
            });
        }
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", browser.display()));
        drop((cmd_r, resp_w));
        let (tx, from) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(resp_r);
            loop {
                let mut buf = Vec::new();
                match r.read_until(0, &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        if buf.last() == Some(&0) {
                            buf.pop();
                        }
                        let Ok(v) = serde_json::from_slice::<Value>(&buf) else {
                            break;
                        };
                        if tx.send(v).is_err() {
                            break;
                        }
                    }
                }
            }
        });
        Cdp {
            child,
            to: Some(cmd_w),
            from,
            next_id: 0,
            events: Vec::new(),
            deadline: Instant::now() + PAGE_TIMEOUT,
            stderr_path,
        }
    }

    fn stderr_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.stderr_path).unwrap_or_default();
        let lines: Vec<&str> = text.lines().filter(|l| !l.contains("dbus")).collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    }

    fn recv(&mut self, what: &str) -> Value {
        let left = self.deadline.saturating_duration_since(Instant::now());
        match self.from.recv_timeout(left) {
            Ok(v) => v,
            Err(e) => panic!(
                "chromium: no {what} ({e:?}, {}s limit); stderr:\n{}",
                PAGE_TIMEOUT.as_secs(),
                self.stderr_tail()
            ),
        }
    }

    /// Sends one command (to `session`, or the browser) and returns its result.
    fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        let to = self.to.as_mut().expect("pipe open");
        if let Err(e) = to.write_all(&bytes).and_then(|_| to.flush()) {
            panic!(
                "chromium: writing {method}: {e}; stderr:\n{}",
                self.stderr_tail()
            );
        }
        loop {
            let m = self.recv(&format!("answer to {method}"));
            if m.get("id").and_then(Value::as_u64) == Some(id) {
                if let Some(err) = m.get("error") {
                    panic!("chromium: {method} failed: {err}");
                }
                return m["result"].clone();
            }
            self.events.push(m);
        }
    }

    fn wait_event(&mut self, method: &str) {
        if self.events.iter().any(|e| e["method"] == method) {
            return;
        }
        loop {
            let m = self.recv(&format!("event {method}"));
            let hit = m["method"] == method;
            self.events.push(m);
            if hit {
                return;
            }
        }
    }

    /// Collects events for `d` (late console messages, failed loads).
    fn settle(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while let Ok(m) = self
            .from
            .recv_timeout(end.saturating_duration_since(Instant::now()))
        {
            self.events.push(m);
        }
    }

    /// Asks the browser to close and waits for it.
    fn close(&mut self) {
        let id = self.next_id + 1;
        if let Some(to) = self.to.as_mut() {
            let _ =
                to.write_all(format!("{{\"id\":{id},\"method\":\"Browser.close\"}}\0").as_bytes());
        }
        self.to = None;
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Cdp {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// What one page load showed.
struct PageLoad {
    /// Console errors, exceptions, failed loads, undecoded images.
    errors: Vec<String>,
    /// Other console messages and log entries (shown, not failed on).
    notes: Vec<String>,
    /// `{title, rows, images, svgs}` of the loaded page.
    dom: Value,
    /// The screenshot PNG as written.
    screenshot: Vec<u8>,
}

fn console_text(args: &Value) -> String {
    args.as_array()
        .map(|a| {
            a.iter()
                .map(|x| match &x["value"] {
                    Value::String(s) => s.clone(),
                    Value::Null => x["description"].as_str().unwrap_or("?").to_string(),
                    v => v.to_string(),
                })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_default()
}

/// Opens `html` in headless Chromium at WIDTH×HEIGHT, collects its console errors and
/// writes a screenshot to `screenshot`.
fn open_page(browser: &Path, html: &Path, screenshot: &Path) -> PageLoad {
    let work = screenshot.with_extension("chromium");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let url = format!("file://{}", std::fs::canonicalize(html).unwrap().display());
    let mut cdp = Cdp::launch(browser, &work);
    let target = cdp.call(None, "Target.createTarget", json!({"url": "about:blank"}));
    let target_id = target["targetId"].as_str().unwrap().to_string();
    let attached = cdp.call(
        None,
        "Target.attachToTarget",
        json!({"targetId": target_id, "flatten": true}),
    );
    let sid = attached["sessionId"].as_str().unwrap().to_string();
    let s = Some(sid.as_str());
    for domain in ["Page", "Runtime", "Log", "Network"] {
        cdp.call(s, &format!("{domain}.enable"), json!({}));
    }
    cdp.call(
        s,
        "Emulation.setDeviceMetricsOverride",
        json!({"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": false}),
    );
    let nav = cdp.call(s, "Page.navigate", json!({"url": url}));
    let mut errors = Vec::new();
    if let Some(e) = nav.get("errorText").and_then(Value::as_str) {
        errors.push(format!("navigation to {url} failed: {e}"));
    } else {
        cdp.wait_event("Page.loadEventFired");
    }
    cdp.settle(Duration::from_millis(300));
    let probe = "JSON.stringify({title: document.title, \
                 rows: document.querySelectorAll('tr[id^=\"instant-\"]').length, \
                 images: document.images.length, \
                 svgs: document.querySelectorAll('svg').length, \
                 broken: Array.from(document.images)\
                   .filter(i => !i.complete || i.naturalWidth === 0)\
                   .map(i => i.src.slice(0, 100))})";
    let r = cdp.call(
        s,
        "Runtime.evaluate",
        json!({"expression": probe, "returnByValue": true}),
    );
    let dom: Value = serde_json::from_str(r["result"]["value"].as_str().unwrap_or("{}")).unwrap();
    for src in dom["broken"].as_array().into_iter().flatten() {
        errors.push(format!(
            "image did not load: {}",
            src.as_str().unwrap_or("?")
        ));
    }
    let shot = cdp.call(s, "Page.captureScreenshot", json!({"format": "png"}));
    let png = base64::engine::general_purpose::STANDARD
        .decode(shot["data"].as_str().unwrap_or(""))
        .unwrap();
    std::fs::write(screenshot, &png).unwrap();
    cdp.close();

    let mut urls = std::collections::HashMap::new();
    let mut notes = Vec::new();
    for e in &cdp.events {
        let p = &e["params"];
        match e["method"].as_str().unwrap_or("") {
            "Runtime.consoleAPICalled" => {
                let kind = p["type"].as_str().unwrap_or("?");
                let msg = format!("console.{kind}: {}", console_text(&p["args"]));
                if matches!(kind, "error" | "assert") {
                    errors.push(msg);
                } else {
                    notes.push(msg);
                }
            }
            "Runtime.exceptionThrown" => {
                let d = &p["exceptionDetails"];
                let text = d["exception"]["description"]
                    .as_str()
                    .or(d["text"].as_str())
                    .unwrap_or("?");
                errors.push(format!("uncaught exception: {text}"));
            }
            "Log.entryAdded" => {
                let entry = &p["entry"];
                let msg = format!(
                    "log {} ({}): {} {}",
                    entry["level"].as_str().unwrap_or("?"),
                    entry["source"].as_str().unwrap_or("?"),
                    entry["text"].as_str().unwrap_or(""),
                    entry["url"].as_str().unwrap_or("")
                );
                if entry["level"] == "error" {
                    errors.push(msg);
                } else {
                    notes.push(msg);
                }
            }
            "Network.requestWillBeSent" => {
                let url = p["request"]["url"].as_str().unwrap_or("?");
                urls.insert(
                    p["requestId"].as_str().unwrap_or("").to_string(),
                    url.to_string(),
                );
            }
            "Network.loadingFailed" => {
                let id = p["requestId"].as_str().unwrap_or("");
                let url = urls.get(id).map(String::as_str).unwrap_or("?");
                errors.push(format!(
                    "load failed: {url}: {}",
                    p["errorText"].as_str().unwrap_or("?")
                ));
            }
            _ => {}
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    PageLoad {
        errors,
        notes,
        dom,
        screenshot: png,
    }
}

/// PNG signature, size, WIDTH×HEIGHT, and not one flat colour. Returns the count of
/// pixels that differ from the first one.
fn check_screenshot(path: &Path, bytes: &[u8], min_bytes: usize) -> usize {
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}: no PNG signature",
        path.display()
    );
    assert!(
        bytes.len() > min_bytes,
        "{}: {} bytes, expected more than {min_bytes}",
        path.display(),
        bytes.len()
    );
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(
        (info.width, info.height),
        (WIDTH, HEIGHT),
        "{}",
        path.display()
    );
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let n = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let first = &px[..n];
    let differ = px.chunks(n).filter(|c| *c != first).count();
    assert!(
        differ > 0,
        "{}: one uniform colour {first:?}",
        path.display()
    );
    differ
}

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
    let input = json!({"summary": {"title": "pinna report (Chromium check)", "instants": instants,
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
    let Some(browser) = browser() else { return };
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
