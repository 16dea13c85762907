//! Headless Chromium for the report tests (`report_chromium.rs`, the batch report of
//! `cycle_batch_cli.rs`): a page is opened over the DevTools protocol on
//! `--remote-debugging-pipe` (fd 3 in, fd 4 out, NUL-terminated JSON), because
//! Chromium's stderr log (`--enable-logging=stderr`) neither shows a console message's
//! level nor reports a resource that failed to load. Counted as errors:
//! `console.error`/`console.assert`, uncaught exceptions, `error` entries of the Log
//! domain (e.g. "Failed to load resource"), failed network loads, a failed navigation,
//! and images that did not decode.
//!
//! [`browser`] finds `chromium`, `chromium-browser` or `google-chrome` on PATH
//! (scripts/setup.sh installs Debian's `chromium`). Without one it returns `None` (the
//! caller skips) with a message, unless PINNA_REQUIRE_CHROMIUM is set, or CI is set and
//! PINNA_SKIP_CHROMIUM is not 1: then it panics.

use super::find_on_path;
use base64::Engine;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub const BROWSERS: &[&str] = &["chromium", "chromium-browser", "google-chrome"];
pub const WIDTH: u32 = 1280;
pub const HEIGHT: u32 = 2000;
/// Per page: launch, load, screenshot and close.
const PAGE_TIMEOUT: Duration = Duration::from_secs(40);

fn env_set(name: &str) -> bool {
    std::env::var_os(name).is_some_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// The browser, or `None` (skip `what`) where it is absent and not required.
pub fn browser(what: &str) -> Option<PathBuf> {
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
    eprintln!("SKIPPED {what}: none of {BROWSERS:?} on PATH (scripts/setup.sh installs it)");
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
pub struct PageLoad {
    /// Console errors, exceptions, failed loads, undecoded images.
    pub errors: Vec<String>,
    /// Other console messages and log entries (shown, not failed on).
    pub notes: Vec<String>,
    /// `{title, rows, tables, images, svgs, broken}` of the loaded page: `rows` counts
    /// `tr[id^="instant-"]`, `tables` maps each `table[id]` to its body's row count.
    pub dom: Value,
    /// The screenshot PNG as written.
    pub screenshot: Vec<u8>,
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
pub fn open_page(browser: &Path, html: &Path, screenshot: &Path) -> PageLoad {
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
                 tables: Object.fromEntries(Array.from(document.querySelectorAll('table[id]'))\
                   .map(t => [t.id, t.tBodies.length ? t.tBodies[0].rows.length : 0])), \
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
pub fn check_screenshot(path: &Path, bytes: &[u8], min_bytes: usize) -> usize {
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
