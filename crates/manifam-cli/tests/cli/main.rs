//! Tests that drive the real `manifam` binary (ripgrep style).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod commands;
mod config;
mod external;
mod resume;
mod rounds;
mod run;
mod workers;

const TASK: &str = "regions12";

fn manifam() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_manifam"));
    c.env_remove("MANIFAM_TEST_ABORT_AFTER_BATCHES");
    c
}

fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("manifam starts");
    assert!(
        out.status.success(),
        "failed: {:?}\nstdout:\n{}\nstderr:\n{}",
        cmd,
        text(&out.stdout),
        text(&out.stderr)
    );
    out
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// The files of a directory tree with their bytes, sorted by path.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
                out.push((p.clone(), std::fs::read(&p).unwrap(), mtime));
            }
        }
    }
    out.sort();
    out
}

/// `manifam run` of the built-in test task with the quick parameters and a target success rate
/// that the quick budget reaches, so that every stage runs.
fn quick_run(dir: &Path, seed: u64) -> Command {
    let cfg = dir.with_extension("toml");
    std::fs::write(
        &cfg,
        format!("[evaluator]\nbuiltin = {TASK:?}\n[pipeline]\nc_succ_rate = 0.9\n"),
    )
    .unwrap();
    let mut c = manifam();
    c.arg("run")
        .arg(&cfg)
        .args(["--quick", "--seed", &seed.to_string(), "--out"])
        .arg(dir);
    c
}

/// Runs `quick_run` into `dir` with the first seed from 1 whose run finds a winner, and returns
/// that seed. (Which seeds win is fixed by the pipeline, so this is deterministic; searching keeps
/// the tests meaningful when the pipeline's numerics change.)
fn winning_run(dir: &Path) -> u64 {
    for seed in 1..=12 {
        if dir.exists() {
            std::fs::remove_dir_all(dir).unwrap();
        }
        let out = quick_run(dir, seed).output().unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        if summary["target_met"] == true {
            return seed;
        }
    }
    panic!("no seed in 1..=12 gives a winner for the quick test run");
}

fn stored_count(dir: &Path) -> u64 {
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    conn.query_row("SELECT COUNT(*) FROM evaluations", [], |r| {
        r.get::<_, i64>(0)
    })
    .unwrap() as u64
}

fn eval_theta(cfg: &Path, theta: &str) -> (serde_json::Value, String) {
    let out = run_ok(manifam().arg("eval").arg(cfg).args(["--theta", theta]));
    (
        serde_json::from_slice(&out.stdout).unwrap(),
        text(&out.stderr),
    )
}

/// `manifam eval --theta` that must fail: exit 1, and its stderr.
fn eval_theta_fails(cfg: &Path, theta: &str) -> String {
    let out = manifam()
        .arg("eval")
        .arg(cfg)
        .args(["--theta", theta])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        out.stdout.is_empty(),
        "no outcome printed: {}",
        text(&out.stdout)
    );
    text(&out.stderr)
}

// ---- Faults: outages, poison θ, orphans, validation, bounded resources, damaged stores ----

/// A config in `dir` for an external `command`, 2-D Ω, with `extra` lines in `[evaluator]`.
fn command_config(dir: &Path, name: &str, command: &[&str], extra: &str) -> PathBuf {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(
        &cfg,
        format!(
            "task = \"faults\"\nseed = 3\n[space]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\n[evaluator]\ncommand = {command:?}\n{extra}\n[pipeline]\nc_succ_rate = 0.9\n"
        ),
    )
    .unwrap();
    cfg
}

/// Live processes whose command line holds `marker`.
fn processes_with(marker: &str) -> usize {
    let marker = marker.as_bytes();
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .bytes()
                .all(|b| b.is_ascii_digit())
        })
        .filter(|e| {
            std::fs::read(e.path().join("cmdline"))
                .map(|c| c.windows(marker.len()).any(|w| w == marker))
                .unwrap_or(false)
        })
        .count()
}

/// Polls until `done(count)` or a generous deadline (the machine may be loaded); the last count.
fn poll_processes(marker: &str, done: impl Fn(usize) -> bool) -> usize {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        let n = processes_with(marker);
        if done(n) || std::time::Instant::now() > deadline {
            return n;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// model.json (or its absence), every candidate and samples.csv are byte-identical.
fn same_outputs(a: &Path, b: &Path) {
    assert_eq!(
        std::fs::read(a.join("model.json")).ok(),
        std::fs::read(b.join("model.json")).ok(),
        "model.json differs"
    );
    for e in std::fs::read_dir(a.join("candidates")).unwrap() {
        let name = e.unwrap().file_name();
        assert_eq!(
            std::fs::read(a.join("candidates").join(&name)).unwrap(),
            std::fs::read(b.join("candidates").join(&name)).unwrap(),
            "candidate {name:?} differs"
        );
    }
    assert_eq!(
        std::fs::read(a.join("samples.csv")).unwrap(),
        std::fs::read(b.join("samples.csv")).unwrap(),
        "samples.csv differs"
    );
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// The outcome counts of an `eval --random` answer, without its timings.
fn text_of_counts(stdout: &[u8]) -> String {
    let v: serde_json::Value = serde_json::from_slice(stdout).unwrap();
    format!("{} {}", v["successes"], v["labels"])
}
