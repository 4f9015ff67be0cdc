//! The report opens offline in a real browser: headless Chromium renders the report of a real
//! `manifam run --quick`, every referenced file exists, the pictures are actually drawn, and a
//! hostile label stays text in the parsed page.
//!
//! Needs Debian's `chromium` package (`.ci/run` installs it). Without it the tests fail, here as
//! in CI, so no run of the suite passes without having looked.

// Only part of the synthetic run is needed here.
#[allow(dead_code)]
#[path = "support/synthetic.rs"]
mod synthetic;

use manifam_cli::report::{write_report, ReportOptions, ASSETS_DIR};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const INSTALL: &str = "apt-get update && apt-get install -y chromium";

/// The Chromium executable; without one the test fails, saying how to install it.
fn chromium() -> &'static str {
    for name in ["chromium", "chromium-browser"] {
        let found = Command::new(name)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if found {
            return name;
        }
    }
    panic!("headless Chromium is required to test the HTML report: {INSTALL}");
}

/// Runs headless Chromium on `page` with `extra` arguments and a fresh profile; returns stdout.
fn run_chromium(browser: &str, page: &Path, extra: &[String]) -> String {
    let profile = tempfile::tempdir().unwrap();
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting chromium");
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s
    });
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "chromium exited with {status}");
            break;
        }
        if start.elapsed() > Duration::from_secs(120) {
            child.kill().unwrap();
            panic!("chromium did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    reader.join().unwrap()
}

fn screenshot(browser: &str, page: &Path, png: &Path) -> image::RgbImage {
    run_chromium(
        browser,
        page,
        &[
            format!("--screenshot={}", png.display()),
            "--window-size=1400,4000".into(),
        ],
    );
    assert!(png.is_file(), "chromium wrote no screenshot");
    image::open(png).unwrap().to_rgb8()
}

/// Pixels with a clear hue (plotted points, ellipses in colour): the page's own styling has few.
fn saturated_pixels(img: &image::RgbImage) -> usize {
    img.pixels()
        .filter(|p| {
            let (lo, hi) = (p.0.iter().min().unwrap(), p.0.iter().max().unwrap());
            hi - lo > 60
        })
        .count()
}

fn references(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for (i, _) in html.match_indices(attr) {
            let rest = &html[i + attr.len()..];
            out.push(rest[..rest.find('"').unwrap()].to_string());
        }
    }
    out
}

/// A real quick run through the binary (a test function: quick, and its modes are known).
fn quick_run(dir: &Path) -> PathBuf {
    let run = dir.join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_manifam"))
        .args([
            "run",
            "regions12",
            "--quick",
            "--quiet",
            "--seed",
            "0",
            "--out",
        ])
        .arg(&run)
        .output()
        .unwrap();
    // A run whose candidates all miss the target exits non-zero but is finished, and has a report.
    assert!(
        out.status.success() || run.join("summary.json").is_file(),
        "manifam run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    run
}

#[test]
fn report_of_a_quick_run_renders_in_headless_chromium() {
    let browser = chromium();
    let tmp = tempfile::tempdir().unwrap();
    let run = quick_run(tmp.path());
    let page = write_report(&run, &ReportOptions::default()).unwrap();
    let html = std::fs::read_to_string(&page).unwrap();

    // Five Figure 3 panels and a scatter per strategy; two panels when no candidate won.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    // The model's own Gaussians: the default prunes strategies that fail near their centre, so
    // it may hold fewer than the candidate's k.
    let strategies = std::fs::read_to_string(run.join("model.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|m| m["gmm"]["weights"].as_array().map(|w| w.len()));
    let expected = match (summary["best"]["k"].as_u64(), strategies) {
        (Some(_), Some(k)) => 5 + k,
        _ => 2,
    };
    let refs = references(&html);
    assert!(
        refs.len() >= expected,
        "{} references in the page, expected at least {expected}",
        refs.len()
    );
    for r in &refs {
        assert!(!r.contains("://"), "{r} is not a local file");
        assert!(run.join(r).is_file(), "{r} is referenced but missing");
    }

    // The parsed page has the tables and every picture.
    let dom = run_chromium(browser, &page, &["--dump-dom".into()]);
    assert!(
        dom.contains("<table class=\"table2\">"),
        "no Table 2 in the DOM"
    );
    assert!(
        dom.contains("<table class=\"stages\">"),
        "no stage table in the DOM"
    );
    assert_eq!(dom.matches("<img ").count(), html.matches("<img ").count());

    let shot = screenshot(browser, &page, &tmp.path().join("report.png"));
    assert_eq!(shot.dimensions(), (1400, 4000));
    let non_white = shot
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c < 235))
        .count();
    assert!(
        non_white > 100_000,
        "the screenshot is nearly blank ({non_white} non-white pixels)"
    );

    // The same page without its pictures: the plots' colour must disappear with them, which shows
    // the browser really drew the files.
    std::fs::rename(run.join(ASSETS_DIR), tmp.path().join("hidden")).unwrap();
    let bare = screenshot(browser, &page, &tmp.path().join("bare.png"));
    let (with, without) = (saturated_pixels(&shot), saturated_pixels(&bare));
    assert!(
        with > 4 * without.max(1000),
        "pictures did not render: {with} coloured pixels with them, {without} without"
    );
}

#[test]
fn a_hostile_label_stays_text_in_the_parsed_page() {
    let browser = chromium();
    let tmp = tempfile::tempdir().unwrap();
    synthetic::write_run(tmp.path(), 9).unwrap();
    let page = write_report(tmp.path(), &ReportOptions::default()).unwrap();
    let dom = run_chromium(browser, &page, &["--dump-dom".into()]);
    assert!(
        !dom.to_ascii_lowercase().contains("<script"),
        "a label became a script element"
    );
    assert!(
        dom.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
        "the hostile label is not shown as text"
    );
    assert!(!dom.contains("<b>&amp;</b>"), "the task name became markup");
}
