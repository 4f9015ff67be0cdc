//! Tests that drive the real `manifam` binary (ripgrep style).

use manifam::family::Family;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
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

/// A run whose candidates all miss the target (a noisy task succeeds at most 90 % of the time,
/// the target is 97 %) still hands out its closest candidate, says so, and exits 0.
#[test]
fn a_near_miss_writes_the_closest_model_marked_target_not_met() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("near");
    let cfg = dir.with_extension("toml");
    std::fs::write(
        &cfg,
        "[evaluator]\nbuiltin = \"noisy-ring6\"\n[pipeline]\nc_succ_rate = 0.97\n",
    )
    .unwrap();
    let out = run_ok(
        manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--seed", "1", "--out"])
            .arg(&dir),
    );
    assert!(
        text(&out.stderr).contains("no candidate reached the target success rate"),
        "{}",
        text(&out.stderr)
    );
    let model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
    assert_eq!(model["target_met"], false);
    let rate = model["success_rate"].as_f64().unwrap();
    assert!(rate < 0.95, "the closest candidate's rate {rate}");
    Family::load(&dir.join("model.json")).expect("a planner can load it");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["target_met"], false);
    assert_eq!(summary["best"]["success_rate"].as_f64().unwrap(), rate);
}

#[test]
fn tasks_lists_builtins_with_dimensions() {
    let out = run_ok(manifam().arg("tasks"));
    let s = text(&out.stdout);
    for name in [
        "ring6",
        "regions12",
        "ellipsoids16",
        "rotate2d-a",
        "rotate3d",
        "rotate3d-wide",
    ] {
        let line = s
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing in\n{s}"));
        assert!(line.contains("d="), "{line}");
    }
}

#[test]
fn run_writes_every_output_and_refuses_to_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let seed = winning_run(&dir);
    std::fs::remove_dir_all(&dir).unwrap();
    let out = run_ok(quick_run(&dir, seed).arg("--threads").arg("2"));
    let table = text(&out.stdout);
    assert!(
        table.contains("squared distance") && table.contains("winner: m ="),
        "{table}"
    );

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["task"], TASK);
    assert_eq!(summary["seed"], seed);
    assert_eq!(summary["threads"], 2);
    assert_eq!(summary["manifam_version"], env!("CARGO_PKG_VERSION"));
    let best = &summary["best"];
    for key in ["m", "k", "r", "squared_distance", "success_rate"] {
        assert!(best[key].is_number(), "best.{key} in {best}");
    }
    let candidates = summary["candidates"].as_array().unwrap();
    assert!(!candidates.is_empty());
    for c in candidates {
        let (m, k) = (c["m"].as_u64().unwrap(), c["k"].as_u64().unwrap());
        let file = dir.join(format!("candidates/m{m}_k{k}.json"));
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
        assert_eq!(json["format"], "manifam.family.v1", "{}", file.display());
        assert_eq!(
            json.get("discarded").and_then(|d| d.as_str()),
            c["discarded"].as_str(),
            "{}",
            file.display()
        );
        assert!(c["evaluations"].as_u64().unwrap() > 0);
    }
    let stages: Vec<&str> = summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    assert!(
        stages.contains(&"stratified") && stages.contains(&"refine"),
        "{stages:?}"
    );
    for s in summary["stages"].as_array().unwrap() {
        let (total, evaluator, store) = (
            s["seconds"].as_f64().unwrap(),
            s["evaluator_seconds"].as_f64().unwrap(),
            s["store_seconds"].as_f64().unwrap(),
        );
        assert!(
            evaluator >= 0.0 && store >= 0.0 && evaluator + store <= total + 1e-3,
            "the parts of a stage's time exceed it: {s}"
        );
    }
    assert_eq!(summary["config"]["evaluator"]["builtin"]["name"], TASK);
    assert_eq!(summary["slice_dims"].as_array().unwrap().len(), 2);

    let family = Family::load(&dir.join("model.json")).unwrap();
    assert_eq!(family.m() as u64, best["m"].as_u64().unwrap());
    assert_eq!(family.k() as u64, best["k"].as_u64().unwrap());
    assert_eq!(family.seed, seed);
    // The winner's validation samples, counted per strategy, reproduce its success rate.
    assert_eq!(family.strategies.len(), family.k());
    let (samples, successes) = family
        .strategies
        .iter()
        .fold((0, 0), |(n, s), t| (n + t.samples, s + t.successes));
    assert_eq!(
        successes as f64 / samples as f64,
        best["success_rate"].as_f64().unwrap()
    );

    // samples.csv: one row per evaluation, pinned columns, stage names.
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let mut expected = "stage,m,k,iteration,batch,index,success,score,label".to_string();
    for n in &family.names {
        expected.push(',');
        expected.push_str(n);
    }
    assert_eq!(header, expected);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, summary["evaluations"].as_u64().unwrap());
    assert_eq!(rows.len() as u64, stored_count(&dir));
    let successes = rows
        .iter()
        .filter(|r| r.split(',').nth(6) == Some("1"))
        .count() as u64;
    assert_eq!(successes, summary["successes"].as_u64().unwrap());
    assert!(rows[0].starts_with("stratified,0,0,0,0,0,"), "{}", rows[0]);

    // A finished run is refused, untouched.
    let before = snapshot(&dir);
    let again = quick_run(&dir, seed).output().unwrap();
    assert_eq!(again.status.code(), Some(2), "{}", text(&again.stderr));
    assert!(text(&again.stderr).contains("--force"));
    assert_eq!(
        snapshot(&dir),
        before,
        "the refused run changed the directory"
    );

    // --force starts over and reproduces the model bit for bit.
    let model = std::fs::read(dir.join("model.json")).unwrap();
    run_ok(quick_run(&dir, seed).args(["--force", "--threads", "1"]));
    assert_eq!(
        std::fs::read(dir.join("model.json")).unwrap(),
        model,
        "thread count changed the model"
    );

    // `sample`: CSV with the parameter names as header.
    let out = run_ok(
        manifam()
            .arg("sample")
            .arg(dir.join("model.json"))
            .args(["-n", "25", "--seed", "4"]),
    );
    let s = text(&out.stdout);
    let mut lines = s.lines();
    assert_eq!(lines.next().unwrap(), family.names.join(","));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 25);
    assert!(rows.iter().all(|r| r.len() == family.dim()));
    let again = run_ok(
        manifam()
            .arg("sample")
            .arg(dir.join("model.json"))
            .args(["-n", "25", "--seed", "4"]),
    );
    assert_eq!(again.stdout, out.stdout, "same seed, same samples");
    let one = run_ok(manifam().arg("sample").arg(dir.join("model.json")).args([
        "-n",
        "5",
        "--strategy",
        "0",
    ]));
    assert_eq!(text(&one.stdout).lines().count(), 6);
    let bad = manifam()
        .arg("sample")
        .arg(dir.join("model.json"))
        .args(["-n", "5", "--strategy", "99"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2), "{}", text(&bad.stderr));

    // Every candidate file, discarded or not, can be sampled.
    for c in candidates {
        let file = dir.join(format!("candidates/m{}_k{}.json", c["m"], c["k"]));
        let out = run_ok(manifam().arg("sample").arg(&file).args(["-n", "3"]));
        assert_eq!(text(&out.stdout).lines().count(), 4, "{}", file.display());
    }

    // `report` is wired to the report writer.
    let out = run_ok(manifam().arg("report").arg(&dir).args(["--slice", "0,1"]));
    assert_eq!(
        text(&out.stdout).trim(),
        dir.join("report.html").to_string_lossy()
    );
    assert!(dir.join("report.html").is_file());
    let bad = manifam()
        .arg("report")
        .arg(&dir)
        .args(["--slice", "0,1,2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    // --model-samples caps Figure 3's model panels (the paper's 3-D column draws 100).
    let html = || std::fs::read_to_string(dir.join("report.html")).unwrap();
    let panel_counts = |page: &str| -> Vec<usize> {
        page.match_indices(" fresh samples of GMM_")
            .map(|(i, _)| {
                let digits = page[..i]
                    .chars()
                    .rev()
                    .take_while(char::is_ascii_digit)
                    .count();
                page[i - digits..i].parse().unwrap()
            })
            .collect()
    };
    let full = panel_counts(&html());
    assert_eq!(full.len(), 2, "rows 4 and 5 of Figure 3");
    assert!(full.iter().all(|&n| n > 3), "{full:?}");
    run_ok(
        manifam()
            .arg("report")
            .arg(&dir)
            .args(["--model-samples", "3"]),
    );
    assert_eq!(panel_counts(&html()), [3, 3]);
    let bad = manifam()
        .arg("report")
        .arg(&dir)
        .args(["--model-samples", "0"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(text(&bad.stderr).contains("--model-samples"));
}

/// The (stage number, ordinal of its first batch, number of batches) of each stage, in run order,
/// read from a finished store.
fn batches_per_stage(dir: &Path) -> Vec<(i64, u64, u64)> {
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    let mut stmt = conn
        .prepare(
            "SELECT stage, m, k, iteration, batch FROM evaluations WHERE idx = 0 ORDER BY rowid",
        )
        .unwrap();
    let keys: Vec<[i64; 5]> = stmt
        .query_map([], |r| {
            Ok([r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?])
        })
        .unwrap()
        .map(Result::unwrap)
        .collect();
    let mut runs: Vec<(i64, u64, u64)> = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        match runs.last_mut() {
            Some(last) if last.0 == k[0] => last.2 += 1,
            _ => runs.push((k[0], i as u64 + 1, 1)),
        }
    }
    // Stages recur (refine and variance search once per candidate): keep each one's first run.
    let mut out: Vec<(i64, u64, u64)> = Vec::new();
    for r in runs {
        if !out.iter().any(|o| o.0 == r.0) {
            out.push(r);
        }
    }
    out
}

fn outputs_equal(a: &Path, b: &Path) {
    assert_eq!(
        std::fs::read(a.join("model.json")).unwrap(),
        std::fs::read(b.join("model.json")).unwrap(),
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

fn served_and_evaluated(stderr: &str) -> (u64, u64) {
    let line = stderr
        .lines()
        .rev()
        .find(|l| l.contains("served from the store"))
        .expect("a resume summary line");
    let nums: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    (nums[0], nums[1])
}

#[test]
fn crash_in_every_stage_then_resume_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let seed = winning_run(&reference);
    let total = stored_count(&reference);
    let stages = batches_per_stage(&reference);
    assert_eq!(
        stages.iter().map(|s| s.0).collect::<Vec<_>>(),
        // Stage numbers in the order they run: the segment test (6) follows step 1, the
        // volume (7) comes last.
        [0, 1, 6, 2, 3, 4, 5, 7],
        "every stage runs: {stages:?}"
    );
    for (stage, first, count) in stages {
        // Die in the middle of this stage, right after a batch was committed.
        let n = first + count / 2;
        let dir = tmp.path().join(format!("killed-{stage}"));
        let out = quick_run(&dir, seed)
            .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", n.to_string())
            .output()
            .unwrap();
        assert!(
            !out.status.success(),
            "stage {stage}: the run was meant to die after batch {n}"
        );
        assert!(!dir.join("model.json").exists());
        let stored = stored_count(&dir);
        let resumed = run_ok(manifam().arg("resume").arg(&dir).arg("--quiet"));
        let (served, evaluated) = served_and_evaluated(&text(&resumed.stderr));
        assert_eq!(
            served, stored,
            "stage {stage}: every stored evaluation is served, none simulated again"
        );
        assert_eq!(served + evaluated, total, "stage {stage}");
        assert_eq!(stored_count(&dir), total);
        outputs_equal(&reference, &dir);
    }
}

#[test]
fn sigkill_at_any_moment_then_resume_matches() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let seed = winning_run(&reference);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("summary.json")).unwrap()).unwrap();
    let total = summary["evaluations"].as_u64().unwrap();
    // Early, midway and late: the kill comes once the store holds this share of the run.
    for (i, share) in [0.05, 0.5, 0.9].into_iter().enumerate() {
        let dir = tmp.path().join(format!("killed{i}"));
        let mut child = quick_run(&dir, seed)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let target = (share * total as f64) as u64;
        while !dir.join("run.sqlite").exists() || stored_count(&dir) < target.max(1) {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run ended before the store held {target} of {total} evaluations"
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        // The kill landed mid-run: part of the evaluations stored, no outputs written.
        let stored = stored_count(&dir);
        assert!(
            stored >= target.max(1) && stored < total,
            "killed after {stored} of {total} evaluations"
        );
        assert!(!dir.join("summary.json").exists());
        let out = run_ok(manifam().arg("resume").arg(&dir));
        let (served, evaluated) = served_and_evaluated(&text(&out.stderr));
        assert_eq!((served, served + evaluated), (stored, total));
        outputs_equal(&reference, &dir);
    }
}

#[test]
fn a_store_of_another_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = quick_run(&dir, 3)
        .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", "2")
        .output()
        .unwrap();
    assert!(!out.status.success());
    // Another seed into the unfinished run: refused, naming the stored seed.
    let other = quick_run(&dir, 4).output().unwrap();
    assert_eq!(other.status.code(), Some(2));
    assert!(
        text(&other.stderr).contains("seed 3"),
        "{}",
        text(&other.stderr)
    );
    // The same run continues where it stopped (whether or not seed 3 finds a winner).
    let out = quick_run(&dir, 3).output().unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        text(&out.stderr)
    );
    assert!(
        text(&out.stderr).contains("continuing"),
        "{}",
        text(&out.stderr)
    );
    assert!(dir.join("summary.json").exists());
    // A store written by another version is refused by resume.
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    conn.execute(
        "UPDATE meta SET value = '0.0.0-other' WHERE key = 'manifam_version'",
        [],
    )
    .unwrap();
    drop(conn);
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("0.0.0-other"),
        "{}",
        text(&out.stderr)
    );
    // No store at all.
    let out = manifam()
        .arg("resume")
        .arg(tmp.path().join("nothing"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_second_process_on_one_run_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = quick_run(&dir, 3)
        .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", "2")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let before = snapshot(&dir);
    // Hold the directory's lock as a running manifam would.
    let holder = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.join("run.lock"))
        .unwrap();
    holder.try_lock().unwrap();
    for cmd in [quick_run(&dir, 3), {
        let mut c = manifam();
        c.arg("resume").arg(&dir);
        c
    }]
    .iter_mut()
    {
        let out = cmd.output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        assert!(
            text(&out.stderr).contains("another manifam process"),
            "{}",
            text(&out.stderr)
        );
    }
    let forced = quick_run(&dir, 3).arg("--force").output().unwrap();
    assert_eq!(
        forced.status.code(),
        Some(2),
        "--force does not break a lock either"
    );
    assert_eq!(snapshot(&dir), before, "a refused process changes nothing");
    // Once the holder is gone, the run continues.
    drop(holder);
    let out = manifam()
        .arg("resume")
        .arg(&dir)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        text(&out.stderr)
    );
    assert!(dir.join("summary.json").exists());
}

fn config_error(toml: &str, expect: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, toml).unwrap();
    let dir = tmp.path().join("out");
    let out = manifam()
        .arg("run")
        .arg(&cfg)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for e in expect {
        assert!(err.contains(e), "{e:?} missing in: {err}");
    }
    assert!(!dir.exists(), "nothing is written for a bad config");
}

const GOOD_HEAD: &str = "[space]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\n[evaluator]\ncommand = [\"python3\", \"x.py\"]\n";

#[test]
fn config_unknown_key_is_refused() {
    config_error(
        &format!("{GOOD_HEAD}[pipeline]\nc_succ_rat = 0.9\n"),
        &["c_succ_rat", "c_succ_rate"],
    );
    config_error(
        &format!("{GOOD_HEAD}timeout = 3\n"),
        &["timeout", "timeout_s"],
    );
}

#[test]
fn config_missing_key_is_refused() {
    config_error(
        "[space]\nlower = [0.0]\n[evaluator]\ncommand = [\"x\"]\n",
        &["upper"],
    );
    config_error("[evaluator]\ncommand = [\"x\"]\n", &["[space]"]);
}

#[test]
fn config_wrong_type_is_refused() {
    config_error(
        &format!("{GOOD_HEAD}[pipeline]\nc_succ_rate = \"high\"\n"),
        &["pipeline.c_succ_rate", "high"],
    );
    config_error(
        &format!("{GOOD_HEAD}workers = \"four\"\n"),
        &["evaluator.workers", "four"],
    );
}

#[test]
fn config_out_of_range_value_is_refused() {
    config_error(
        &format!("{GOOD_HEAD}[pipeline]\nc_succ_rate = 1.5\n"),
        &["c_succ_rate", "1.5"],
    );
    config_error(
        &format!("{GOOD_HEAD}workers = 0\n"),
        &["evaluator.workers = 0"],
    );
    config_error(
        "[space]\nlower = [0.0]\nupper = [-1.0]\n[evaluator]\ncommand = [\"x\"]\n",
        &["[space]", "lower bound 0"],
    );
}

#[test]
fn config_unknown_builtin_and_syntax_error_are_refused() {
    config_error(
        "[evaluator]\nbuiltin = \"no-such-task\"\n",
        &["no-such-task", "ring6"],
    );
    config_error("[space\n", &["line 1"]);
}

#[test]
fn bad_command_lines_exit_2() {
    let out = manifam()
        .args(["run", "no-such-task", "--out", "x"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("manifam tasks"));
    let out = manifam().args(["run", "ring6"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "missing --out is a usage error");
    let out = manifam()
        .args(["eval", "ring6", "--theta", "0.1,0.2"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "wrong dimension");
    assert!(text(&out.stderr).contains("6 dimensions"));
}

#[test]
fn a_corrupted_model_file_is_refused_by_sample() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    winning_run(&dir);
    let good = std::fs::read_to_string(dir.join("model.json")).unwrap();
    let cases = [
        ("truncated.json", good[..good.len() / 2].to_string()),
        ("garbage.json", "\u{0}\u{1}not json".to_string()),
        (
            "wrong_format.json",
            good.replace("manifam.family.v1", "manifam.family.v0"),
        ),
    ];
    for (name, content) in cases {
        let p = tmp.path().join(name);
        std::fs::write(&p, content).unwrap();
        let out = manifam()
            .arg("sample")
            .arg(&p)
            .args(["-n", "3"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{name}: {}", text(&out.stderr));
        assert!(out.stdout.is_empty(), "{name}: no CSV for a bad model");
        assert!(
            text(&out.stderr).contains(name),
            "{name}: the message names the file: {}",
            text(&out.stderr)
        );
    }
    let out = manifam()
        .arg("sample")
        .arg(tmp.path().join("missing.json"))
        .args(["-n", "3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn eval_one_theta_and_a_stratified_sample() {
    let out = run_ok(manifam().args(["eval", "ring6", "--theta", "0.5,0.5,0.5,0.5,0.5,0.5"]));
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(o["success"].is_boolean());
    assert!(o.get("score").is_some() && o.get("label").is_some(), "{o}");
    let out = run_ok(manifam().args(["eval", "ring6", "--theta", "5,0.5,0.5,0.5,0.5,0.5"]));
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(o["label"], "out_of_bounds");

    let stats = |threads: &str| {
        let out = run_ok(manifam().args([
            "eval",
            "ring6",
            "--random",
            "2000",
            "--seed",
            "3",
            "--threads",
            threads,
        ]));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let a = stats("1");
    let b = stats("2");
    assert_eq!(a["task"], "ring6");
    assert_eq!(a["evaluations"], 2000);
    let counted: u64 = a["labels"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(counted, 2000);
    let s = a["successes"].as_u64().unwrap();
    assert!(s > 0 && s < 2000, "ring6 has both outcomes: {a}");
    approx::assert_relative_eq!(
        a["success_fraction"].as_f64().unwrap(),
        s as f64 / 2000.0,
        epsilon = 1e-12
    );
    assert!(a["rollouts_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(a["labels"], b["labels"], "thread count changed outcomes");
}

fn external_config(
    dir: &Path,
    mode: &str,
    workers: usize,
    timeout_s: f64,
    retries: u32,
) -> PathBuf {
    let cfg = dir.join(format!("{mode}.toml"));
    let state = dir.join(format!("{mode}.state"));
    std::fs::write(
        &cfg,
        format!(
            "task = \"faulty\"\n[space]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\n[evaluator]\ncommand = [\"python3\", {:?}, {mode:?}, {:?}]\nworkers = {workers}\ntimeout_s = {timeout_s}\nretries = {retries}\n",
            fixture("misbehave.py"),
            state.to_string_lossy()
        ),
    )
    .unwrap();
    cfg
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

#[test]
fn external_worker_that_crashes_is_restarted_then_given_up() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = external_config(tmp.path(), "crash", 1, 10.0, 2);
    let (good, _) = eval_theta(&cfg, "0.1,0.3");
    assert_eq!(
        good,
        serde_json::json!({"success": true, "score": -0.1, "label": null})
    );
    // One θ that always fails: the evaluator is not working for it, and eval says so (exit 1).
    let log = eval_theta_fails(&cfg, "0.7,0.3");
    assert_eq!(
        log.matches("killed it").count(),
        3,
        "first try plus two retries: {log}"
    );
    assert!(
        log.contains("exited") || log.contains("could not send"),
        "{log}"
    );
    assert!(
        log.contains("misbehave worker started"),
        "worker stderr reaches the log: {log}"
    );
    assert!(
        log.contains("the evaluator is down") && log.contains("misbehave.py"),
        "{log}"
    );

    // A crash the restart cures costs nothing.
    let cfg = external_config(tmp.path(), "crash-once", 1, 10.0, 2);
    let (o, log) = eval_theta(&cfg, "0.7,0.3");
    assert_eq!(o["label"], "far");
    assert!(log.contains("restarting it"), "{log}");
}

#[test]
fn an_evaluator_command_that_cannot_start_is_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("missing.toml");
    std::fs::write(
        &cfg,
        "[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\ncommand = [\"no-such-program-xyz\"]\n",
    )
    .unwrap();
    let out = manifam()
        .arg("eval")
        .arg(&cfg)
        .args(["--theta", "0.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no-such-program-xyz"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn external_worker_that_hangs_times_out() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = external_config(tmp.path(), "hang", 1, 0.3, 1);
    let log = eval_theta_fails(&cfg, "0.9,0.9");
    assert!(log.contains("no answer within 0.3 s"), "{log}");
}

#[test]
fn external_worker_that_answers_garbage_or_miscounts_or_nan() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = external_config(tmp.path(), "garbage", 1, 10.0, 1);
    let log = eval_theta_fails(&cfg, "0.9,0.9");
    assert!(log.contains("malformed response"), "{log}");
    let cfg = external_config(tmp.path(), "count", 1, 10.0, 0);
    let log = eval_theta_fails(&cfg, "0.9,0.9");
    assert!(log.contains("0 outcomes for 1"), "{log}");
    let cfg = external_config(tmp.path(), "nan", 1, 10.0, 0);
    let (o, _) = eval_theta(&cfg, "0.9,0.9");
    assert_eq!(
        o,
        serde_json::json!({"success": false, "score": null, "label": "invalid_score"})
    );
}

#[test]
fn failed_chunks_are_sent_again_theta_by_theta_and_only_the_theta_that_fail_alone_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    // 4 workers, 40 θ: four fixed chunks of 10; a request fails when its first θ has θ0 ≥ 0.5.
    // A failed chunk is sent again θ by θ: its θ below 0.5 are answered, those with θ0 ≥ 0.5
    // fail alone and are errors; the chunks that did not fail keep all their answers.
    let cfg = external_config(tmp.path(), "crash", 4, 10.0, 0);
    let out = run_ok(
        manifam()
            .arg("eval")
            .arg(&cfg)
            .args(["--random", "40", "--seed", "11"]),
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let errors = v["labels"]["evaluator_error"].as_u64().unwrap_or(0);
    let far = v["labels"]["far"].as_u64().unwrap_or(0);
    assert!(errors > 0 && far > 0, "{v}");
    assert!(
        errors <= 20,
        "only θ0 ≥ 0.5 (half of the hypercube) can fail: {v}"
    );
    assert!(
        v["successes"].as_u64().unwrap() + far + errors == 40,
        "every other θ is answered: {v}"
    );
    assert_eq!(v["evaluations"], 40);
}

#[test]
fn python_example_evaluator_runs_the_whole_pipeline() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("annulus");
    let out = run_ok(
        manifam()
            .current_dir(repo_root())
            .args(["run", "examples/python/annulus.toml", "--quick", "--out"])
            .arg(&dir),
    );
    assert!(
        text(&out.stdout).contains("winner"),
        "{}",
        text(&out.stdout)
    );
    let family = Family::load(&dir.join("model.json")).unwrap();
    assert_eq!(family.names, ["x", "y", "z"]);
    assert_eq!(family.task, "annulus3");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(log.contains("annulus evaluator ready"), "{log}");
    // Samples from the family mostly land in the ring.
    let out = run_ok(
        manifam()
            .arg("sample")
            .arg(dir.join("model.json"))
            .args(["-n", "400", "--seed", "2"]),
    );
    let csv = text(&out.stdout);
    let inside = csv
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .filter(|t| {
            let r = t[0].hypot(t[1]);
            (0.45..=0.75).contains(&r) && (t[2] - 0.5 * t[0]).abs() < 0.3
        })
        .count();
    assert!(
        inside as f64 / 400.0 > 0.8,
        "{inside} of 400 samples succeed"
    );
}

#[test]
fn render_writes_png_and_gif_for_the_hand_and_refuses_other_tasks() {
    use manifam::Task as _;
    let tmp = tempfile::tempdir().unwrap();
    let task =
        manifam_sim::tasks::Rotate2d::paper_tasks(manifam_sim::tasks::default_hand()).remove(0);
    let theta = manifam_sim::tasks::Rotate2d::rest_theta(task.space());
    let theta: Vec<String> = theta.iter().map(|x| format!("{x:?}")).collect();
    let theta = theta.join(",");
    for (file, magic) in [("strip.png", &b"\x89PNG"[..]), ("anim.gif", &b"GIF8"[..])] {
        let out = tmp.path().join(file);
        let res = run_ok(
            manifam()
                .args(["render", task.name(), "--theta", &theta, "--out"])
                .arg(&out),
        );
        let o: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
        assert!(o["success"].is_boolean());
        assert!(std::fs::read(&out).unwrap().starts_with(magic), "{file}");
    }
    let out = manifam()
        .args(["render", "ring6", "--theta", "0,0,0,0,0,0", "--out"])
        .arg(tmp.path().join("x.png"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("cannot render"));
    let out = manifam()
        .args(["render", task.name(), "--theta", &theta, "--out"])
        .arg(tmp.path().join("x.bmp"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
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

#[test]
fn an_outage_stops_the_run_resumably_and_resume_ends_as_a_clean_run() {
    let tmp = tempfile::tempdir().unwrap();
    let conf = tmp.path().join("conf");
    std::fs::create_dir(&conf).unwrap();
    std::fs::copy(fixture("faults.py"), conf.join("ev.py")).unwrap();
    // A relative path, as users write it: resolved against the config file's directory.
    command_config(
        &conf,
        "run",
        &["python3", "ev.py", "budget", "budget.txt"],
        "workers = 2\ntimeout_s = 20\nretries = 1",
    );
    let run = |out: &Path| {
        manifam()
            .current_dir(&conf)
            .args(["run", "run.toml", "--quick", "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let clean = tmp.path().join("clean");
    let clean_out = run(&clean);

    // The simulator goes down after a few requests.
    std::fs::write(conf.join("budget.txt"), "6").unwrap();
    let down = tmp.path().join("down");
    let out = run(&down);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    for needle in [
        "the evaluator is down",
        "ev.py",
        "licence server unreachable",
        "run.log",
        "manifam resume",
    ] {
        assert!(err.contains(needle), "{needle:?} missing: {err}");
    }
    assert!(
        stored_count(&down) > 0,
        "the batches before the outage are kept"
    );
    let conn = rusqlite::Connection::open(down.join("run.sqlite")).unwrap();
    let errors: i64 = conn
        .query_row(
            "SELECT COUNT(*) FROM evaluations WHERE label = 'evaluator_error'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(errors, 0, "an outage is not recorded as outcomes");
    drop(conn);

    // Back up; resumed from another directory, the run ends as the clean one.
    std::fs::remove_file(conf.join("budget.txt")).unwrap();
    let out = manifam()
        .current_dir(tmp.path())
        .arg("resume")
        .arg(&down)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        clean_out.status.code(),
        "{}",
        text(&out.stderr)
    );
    same_outputs(&clean, &down);
    assert_eq!(summary(&down)["evaluator_errors"]["count"], 0);
}

#[test]
fn poison_theta_alone_become_evaluator_errors_counted_with_their_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let cfg = command_config(
        tmp.path(),
        "poison",
        &["python3", &faults, "poison"],
        "workers = 2\nretries = 0",
    );
    let dir = tmp.path().join("run");
    let out = manifam()
        .arg("run")
        .arg(&cfg)
        .args(["--quick", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.code() == Some(0) || out.status.code() == Some(1),
        "{}",
        text(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let (mut poison, mut errors) = (0u64, 0u64);
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f[8] == "out_of_bounds" {
            // Never sent to the evaluator (the volume's widened Gaussians reach past Ω).
            continue;
        }
        let theta0: f64 = f[9].parse().unwrap();
        let is_error = f[8] == "evaluator_error";
        assert_eq!(
            is_error,
            theta0 > 0.99,
            "exactly the poison θ are errors: {line}"
        );
        poison += (theta0 > 0.99) as u64;
        errors += is_error as u64;
    }
    assert!(poison > 0, "the run met poison θ");
    let s = summary(&dir);
    assert_eq!(s["evaluator_errors"]["count"], errors);
    let reasons = s["evaluator_errors"]["reasons"].as_object().unwrap();
    assert!(reasons.keys().all(|r| r.contains("exited")), "{reasons:?}");
    assert!(
        text(&out.stdout).contains(&format!("{errors} θ ended as evaluator_error")),
        "{}",
        text(&out.stdout)
    );
    let out = run_ok(manifam().arg("report").arg(&dir));
    let page = std::fs::read_to_string(text(&out.stdout).trim()).unwrap();
    assert!(
        page.contains(&format!("{errors} θ ended as evaluator_error")),
        "the report says it too"
    );
}

#[test]
fn with_on_error_abort_a_poison_theta_stops_the_run_resumably_and_resume_after_the_fix_gives_the_model(
) {
    let tmp = tempfile::tempdir().unwrap();
    let flag = tmp.path().join("poisoned");
    let faults = fixture("faults.py");
    let cfg = command_config(
        tmp.path(),
        "abort",
        &["python3", &faults, "poison", flag.to_str().unwrap()],
        "workers = 2\nretries = 1\non_error = \"abort\"",
    );
    let run = |out: &Path| {
        manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let clean = tmp.path().join("clean");
    let clean_out = run(&clean);

    std::fs::write(&flag, "").unwrap();
    let dir = tmp.path().join("run");
    let out = run(&dir);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    for needle in ["fails alone", "on_error = \"abort\"", "manifam resume"] {
        assert!(err.contains(needle), "{needle:?} missing: {err}");
    }
    assert!(!dir.join("model.json").exists(), "the run did not finish");
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    let errors: i64 = conn
        .query_row(
            "SELECT COUNT(*) FROM evaluations WHERE label = 'evaluator_error'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(errors, 0, "nothing is recorded as evaluator_error");
    drop(conn);

    // The simulator is fixed: resuming ends as the run that never met the fault.
    std::fs::remove_file(&flag).unwrap();
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    assert_eq!(
        out.status.code(),
        clean_out.status.code(),
        "{}",
        text(&out.stderr)
    );
    assert!(dir.join("model.json").exists(), "{}", text(&out.stderr));
    same_outputs(&clean, &dir);
}

/// The requests `faults.py keys` logged: (key, θ, seed) for every θ sent with a key.
fn logged_seeds(path: &Path) -> Vec<(String, Vec<f64>, u64)> {
    let mut out = Vec::new();
    for line in std::fs::read_to_string(path).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let Some(key) = v["key"].as_str() else {
            continue;
        };
        let thetas = v["thetas"].as_array().unwrap();
        let seeds = v["seeds"].as_array().unwrap();
        assert_eq!(thetas.len(), seeds.len(), "one seed per θ: {line}");
        for (t, s) in thetas.iter().zip(seeds) {
            let t: Vec<f64> = serde_json::from_value(t.clone()).unwrap();
            out.push((key.to_string(), t, s.as_u64().unwrap()));
        }
    }
    out
}

#[test]
fn requests_carry_a_stable_batch_key_and_seeds_that_do_not_depend_on_the_workers() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let mut logs = Vec::new();
    for workers in [1, 3] {
        let log = tmp.path().join(format!("requests{workers}.jsonl"));
        let cfg = command_config(
            tmp.path(),
            &format!("keys{workers}"),
            &["python3", &faults, "keys", log.to_str().unwrap()],
            &format!("workers = {workers}"),
        );
        let dir = tmp.path().join(format!("run{workers}"));
        let out = manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(dir.join("samples.csv").exists(), "{}", text(&out.stderr));
        let mut seen = logged_seeds(&log);
        assert!(!seen.is_empty());
        assert!(
            seen.iter().any(|(k, _, _)| k.starts_with("stratified/")),
            "keys name the stage: {:?}",
            seen[0]
        );
        seen.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.partial_cmp(&b.1).unwrap()));
        logs.push(seen);
    }
    // Another chunking (1 or 3 workers): each θ of each batch has the same key and seed.
    assert_eq!(logs[0], logs[1]);
    let mut seeds: Vec<u64> = logs[0].iter().map(|(_, _, s)| *s).collect();
    let n = seeds.len();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), n, "every θ of the run has its own seed");
}

#[test]
fn repeats_send_each_theta_r_times_with_its_own_seeds_and_store_every_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let log = tmp.path().join("requests.jsonl");
    let cfg = command_config(
        tmp.path(),
        "repeats",
        &["python3", &faults, "keys", log.to_str().unwrap()],
        "workers = 2\nrepeats = 3",
    );
    let dir = tmp.path().join("run");
    let out = manifam()
        .arg("run")
        .arg(&cfg)
        .args(["--quick", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(dir.join("model.json").exists(), "{}", text(&out.stderr));
    // Per batch key, every θ arrives 3 times, with 3 distinct seeds.
    let mut per_theta: std::collections::HashMap<(String, String), Vec<u64>> = Default::default();
    for (key, theta, seed) in logged_seeds(&log) {
        per_theta
            .entry((key, format!("{theta:?}")))
            .or_default()
            .push(seed);
    }
    assert!(!per_theta.is_empty());
    for ((key, theta), mut seeds) in per_theta {
        assert_eq!(seeds.len(), 3, "{key} {theta}: {seeds:?}");
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 3, "{key} {theta}: repeats share a seed");
    }
    // samples.csv: one row per evaluation, a θ's repeats in consecutive rows.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len() as u64, summary["evaluations"].as_u64().unwrap());
    for group in rows.chunks(3) {
        assert_eq!(
            group[0][9..],
            group[2][9..],
            "a θ's repeats are consecutive"
        );
    }
    assert_eq!(summary["config"]["pipeline"]["repeats"], 3);
    let iv = &summary["best"]["success_interval"];
    let rate = summary["best"]["success_rate"].as_f64().unwrap();
    assert!(
        iv["low"].as_f64().unwrap() <= rate && rate <= iv["high"].as_f64().unwrap(),
        "{iv}"
    );
}

#[test]
fn a_sigkilled_driver_leaves_no_worker_and_resume_gives_the_same_model() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    // A marker in the workers' command lines, to count them.
    let marker = format!("sigkill-driver-{}", std::process::id());
    let cfg = command_config(
        tmp.path(),
        "killed",
        &["python3", &faults, "ok", &marker],
        "workers = 3",
    );
    let run = |out: &Path| {
        let mut c = manifam();
        c.arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(out);
        c
    };
    let clean = tmp.path().join("clean");
    let clean_out = run(&clean).output().unwrap();

    let dir = tmp.path().join("run");
    let mut child = run(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !(dir.join("run.sqlite").exists() && stored_count(&dir) > 0) {
        assert!(
            std::time::Instant::now() < deadline,
            "the run never stored a batch"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert_eq!(
        poll_processes(&marker, |n| n == 0),
        0,
        "the workers end when the driver dies"
    );
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    assert_eq!(
        out.status.code(),
        clean_out.status.code(),
        "{}",
        text(&out.stderr)
    );
    same_outputs(&clean, &dir);
}

#[test]
fn resuming_a_run_of_a_python_function_says_to_resume_from_python() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut config = manifam_run::config::for_builtin("ring6", true).unwrap();
    config.evaluator = manifam_run::config::EvaluatorSpec::Python { function: None };
    // What the Python package leaves when its run stops before the end.
    drop(manifam_run::run::open_run(&dir, config, 0, false).unwrap());
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("resume the run from Python"), "{err}");
    assert!(dir.join("run.sqlite").exists(), "the run is kept");
}

#[test]
fn timeouts_and_retries_kill_the_worker_process_group() {
    let tmp = tempfile::tempdir().unwrap();
    let marker = tmp.path().join("pg-timeout-marker");
    let script = format!(
        "python3 {} hang {}; echo done",
        fixture("misbehave.py"),
        marker.display()
    );
    let cfg = command_config(
        tmp.path(),
        "sh",
        &["sh", "-c", &script],
        "timeout_s = 0.5\nretries = 1",
    );
    let marker = marker.to_string_lossy().into_owned();
    assert_eq!(processes_with(&marker), 0);
    eval_theta_fails(&cfg, "0.9,0.9");
    assert_eq!(
        poll_processes(&marker, |n| n == 0),
        0,
        "hung simulators outlive manifam"
    );
}

#[test]
fn normal_exit_kills_what_the_worker_left_running() {
    let tmp = tempfile::tempdir().unwrap();
    let marker = tmp.path().join("pg-exit-marker");
    let script = format!(
        "python3 -c 'import time; time.sleep(1000)' {} & exec python3 {} crash",
        marker.display(),
        fixture("misbehave.py")
    );
    let cfg = command_config(tmp.path(), "sh", &["sh", "-c", &script], "");
    let marker = marker.to_string_lossy().into_owned();
    let (o, _) = eval_theta(&cfg, "0.1,0.1");
    assert_eq!(o["success"], true);
    assert_eq!(poll_processes(&marker, |n| n == 0), 0);
}

#[test]
fn sigterm_and_sigint_kill_the_workers_too() {
    for signal in ["TERM", "INT"] {
        let tmp = tempfile::tempdir().unwrap();
        let marker = tmp.path().join(format!("pg-sig{signal}-marker"));
        let script = format!(
            "python3 -c 'import time; time.sleep(1000)' {}; echo done",
            marker.display()
        );
        let cfg = command_config(tmp.path(), "sh", &["sh", "-c", &script], "workers = 2");
        let marker = marker.to_string_lossy().into_owned();
        let mut child = manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(tmp.path().join("run"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Each worker is a shell and its python3: all four, so that the signal comes once both
        // workers are started, not while the second one is being started.
        assert!(
            poll_processes(&marker, |n| n >= 4) >= 4,
            "the workers started"
        );
        let status = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let status = child.wait().unwrap();
        assert!(!status.success());
        assert_eq!(
            poll_processes(&marker, |n| n == 0),
            0,
            "SIG{signal} left workers behind"
        );
    }
}

#[test]
fn config_values_that_would_overflow_or_collide_are_refused_with_nothing_written() {
    let tmp = tempfile::tempdir().unwrap();
    let good = format!(
        "command = [\"python3\", {:?}, \"ok\"]\n",
        fixture("faults.py")
    );
    let not_a_program = tmp.path().join("no-shebang");
    std::fs::write(&not_a_program, "echo hi\n").unwrap();
    {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&not_a_program, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let cases: Vec<(String, &str)> = vec![
        (
            format!("[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\n{good}timeout_s = 2e19\n"),
            "timeout_s",
        ),
        (
            format!("[space]\nlower = [-1e308, 0.0]\nupper = [1e308, 1.0]\n[evaluator]\n{good}"),
            "overflows",
        ),
        (
            format!("[space]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\nnames = [\"stage\", \"x\"]\n[evaluator]\n{good}"),
            "column of samples.csv",
        ),
        (
            "[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\ncommand = [\"no-such-program-xyz\"]\n".to_string(),
            "no-such-program-xyz",
        ),
        (
            "[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\ncommand = [\"./missing-sim.sh\"]\n".to_string(),
            "does not exist",
        ),
        (
            format!("[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\ncommand = [{:?}]\n", not_a_program.to_string_lossy()),
            "no-shebang",
        ),
        (
            format!("[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\n{good}[pipeline]\nc_succ_rate = nan\n"),
            "finite",
        ),
    ];
    for (i, (toml, expect)) in cases.iter().enumerate() {
        let cfg = tmp.path().join(format!("case{i}.toml"));
        std::fs::write(&cfg, toml).unwrap();
        let dir = tmp.path().join(format!("out{i}"));
        let out = manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {i}: {err}");
        assert!(err.contains(expect), "case {i}: {expect:?} missing: {err}");
        assert!(!dir.exists(), "case {i} wrote {}", dir.display());
    }
}

#[test]
fn a_broken_evaluator_fails_fast_without_spending_the_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let banner = command_config(
        tmp.path(),
        "banner",
        &["python3", &faults, "banner"],
        "workers = 2\nretries = 1",
    );
    let hang = command_config(
        tmp.path(),
        "hang",
        &["python3", "-c", "import time; time.sleep(3600)"],
        "timeout_s = 0.3\nretries = 0",
    );
    for (cfg, expect) in [
        (&banner, "Welcome to the simulator"),
        (&hang, "no answer within 0.3 s"),
    ] {
        let dir = tmp.path().join(cfg.file_stem().unwrap());
        let out = manifam()
            .arg("run")
            .arg(cfg)
            .args(["--quick", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(
            err.contains("the evaluator is down") && err.contains(expect),
            "{err}"
        );
        assert_eq!(
            stored_count(&dir),
            0,
            "nothing recorded, the budget untouched"
        );
        eval_theta_fails(cfg, "0.1,0.1");
    }
}

#[test]
fn reply_lines_longer_than_the_cap_are_malformed() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let long = command_config(
        tmp.path(),
        "long",
        &["python3", &faults, "long", "100000"],
        "max_reply_bytes = 1000\nretries = 0",
    );
    let err = eval_theta_fails(&long, "0.1,0.1");
    assert!(err.contains("longer than max_reply_bytes = 1000"), "{err}");
    let ok = command_config(
        tmp.path(),
        "ok",
        &["python3", &faults, "ok"],
        "max_reply_bytes = 1000",
    );
    let (o, _) = eval_theta(&ok, "0.1,0.1");
    assert_eq!(o["success"], true);
}

#[test]
fn quiet_keeps_worker_stderr_in_the_log_only() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let cfg = command_config(tmp.path(), "ok", &["python3", &faults, "ok"], "");
    let dir = tmp.path().join("run");
    let out = manifam()
        .arg("run")
        .arg(&cfg)
        .args(["--quick", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        !text(&out.stderr).contains("faults worker started"),
        "{}",
        text(&out.stderr)
    );
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(log.contains("faults worker started"), "{log}");
}

#[test]
fn out_on_a_file_a_foreign_directory_and_bad_slices_are_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("notes.txt");
    std::fs::write(&file, "mine").unwrap();
    let out = quick_run(&file, 1).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert_eq!(std::fs::read(&file).unwrap(), b"mine");

    let foreign = tmp.path().join("mine");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("samples.csv"), "my data").unwrap();
    let before = snapshot(&foreign);
    let out = quick_run(&foreign, 1).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("--force"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(snapshot(&foreign), before, "nothing written");

    let dir = tmp.path().join("run");
    winning_run(&dir);
    for slice in ["1,1", "0,12", "0,99"] {
        let out = manifam()
            .arg("report")
            .arg(&dir)
            .args(["--slice", slice])
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "--slice {slice}: {}",
            text(&out.stderr)
        );
    }

    // A model whose Gaussians reach past Ω: sample says how many θ lie outside.
    let mut model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
    model["variance_scale"] = serde_json::json!(1.0e4);
    let wide = tmp.path().join("wide.json");
    std::fs::write(&wide, model.to_string()).unwrap();
    let out = run_ok(manifam().arg("sample").arg(&wide).args(["-n", "50"]));
    let err = text(&out.stderr);
    assert!(err.contains("of 50 θ lie outside"), "{err}");
    assert_eq!(text(&out.stdout).lines().count(), 51);
    // θ inside Ω get no note: the same model shrunk onto its means (a model that covers a
    // region touching Ω's bounds spills past them at its own scale).
    model["variance_scale"] = serde_json::json!(1.0e-8);
    let narrow = tmp.path().join("narrow.json");
    std::fs::write(&narrow, model.to_string()).unwrap();
    let out = run_ok(manifam().arg("sample").arg(&narrow).args(["-n", "5"]));
    assert!(
        !text(&out.stderr).contains("outside"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_damaged_store_is_named_salvaged_and_resumed_to_the_clean_result() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = tmp.path().join("clean");
    let seed = winning_run(&clean);
    let dir = tmp.path().join("damaged");
    run_ok(&mut quick_run(&dir, seed));
    // Overwrite a page a third of the way into the store (where batch rows lie; with the quick
    // default's larger step 1 the middle page held none, and nothing was lost).
    let store = dir.join("run.sqlite");
    let mut bytes = std::fs::read(&store).unwrap();
    let pages = bytes.len() / 4096;
    assert!(pages > 8, "a store of {pages} pages");
    let at = pages / 3 * 4096;
    bytes[at..at + 4096].fill(0xA5);
    std::fs::write(&store, &bytes).unwrap();

    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&store.display().to_string())
            && err.contains("damaged")
            && err.contains("manifam salvage"),
        "{err}"
    );
    let out = run_ok(manifam().arg("salvage").arg(&dir));
    assert!(
        text(&out.stdout).contains("salvaged"),
        "{}",
        text(&out.stdout)
    );
    assert!(dir.join("run.sqlite.damaged").is_file());
    let out = run_ok(manifam().arg("resume").arg(&dir));
    let (served, evaluated) = served_and_evaluated(&text(&out.stderr));
    assert!(
        served > 0 && evaluated > 0,
        "{served} served, {evaluated} evaluated again"
    );
    // The same model and candidates, byte for byte; samples.csv holds the same rows, the lost
    // batches (evaluated again) at the end.
    assert_eq!(
        std::fs::read(clean.join("model.json")).unwrap(),
        std::fs::read(dir.join("model.json")).unwrap()
    );
    for e in std::fs::read_dir(clean.join("candidates")).unwrap() {
        let name = e.unwrap().file_name();
        assert!(
            std::fs::read(clean.join("candidates").join(&name)).unwrap()
                == std::fs::read(dir.join("candidates").join(&name)).unwrap(),
            "candidate {name:?} differs"
        );
    }
    let rows = |d: &Path| {
        let mut r: Vec<String> = std::fs::read_to_string(d.join("samples.csv"))
            .unwrap()
            .lines()
            .map(String::from)
            .collect();
        r.sort();
        r
    };
    assert!(rows(&clean) == rows(&dir), "samples.csv holds other rows");
}

#[test]
fn the_3d_task_is_usable_by_name_and_as_a_builtin_in_a_config() {
    let out = run_ok(manifam().args([
        "eval",
        "rotate3d",
        "--random",
        "3",
        "--seed",
        "1",
        "--threads",
        "1",
    ]));
    let o: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(o["task"], "rotate3d");
    assert_eq!(o["evaluations"], 3);
    assert!(
        o["success_fraction"].is_number() && o["labels"].is_object(),
        "{o}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("hand3d.toml");
    std::fs::write(&cfg, "[evaluator]\nbuiltin = \"rotate3d-wide\"\n").unwrap();
    let (o, _) = eval_theta(&cfg, "0,0,0,0,0,0,0,0,0");
    assert_eq!(o["success"], false);
    assert_eq!(o["label"], "angle_out_of_range");
}

/// `compare` prints the volumes of two runs of one task with their ratio, draws them, and refuses
/// a run over another Ω or of another task, naming both directories.
#[test]
fn compare_tabulates_volumes_and_refuses_other_tasks() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run_ok(quick_run(&a, 1).arg("--quiet"));
    run_ok(quick_run(&b, 2).arg("--quiet"));
    for dir in [&a, &b] {
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        let model: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
        assert_eq!(summary["volume"], model["volume"]);
        for key in ["fraction", "low", "high", "evaluations"] {
            assert!(
                summary["volume"][key].is_number(),
                "{key}: {}",
                summary["volume"]
            );
        }
    }
    let png = tmp.path().join("compare.png");
    let out = run_ok(
        manifam()
            .arg("compare")
            .arg(&a)
            .arg(&b)
            .arg("--plot")
            .arg(&png),
    );
    let table = text(&out.stdout);
    let lines: Vec<&str> = table.lines().collect();
    assert!(
        lines[0].contains("ratio to first") && lines[0].contains("95 % interval"),
        "{table}"
    );
    assert!(lines[1].contains("1 (reference)"), "{table}");
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    let (va, vb) = (
        summary(&a)["volume"]["fraction"].as_f64().unwrap(),
        summary(&b)["volume"]["fraction"].as_f64().unwrap(),
    );
    assert!(lines[2].contains(&format!("{:.3}", vb / va)), "{table}");
    assert!(png.is_file() && std::fs::metadata(&png).unwrap().len() > 1000);

    let other = tmp.path().join("other");
    run_ok(
        manifam()
            .args(["run", "ring6", "--quick", "--quiet", "--out"])
            .arg(&other),
    );
    let out = manifam()
        .arg("compare")
        .arg(&a)
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("different Ω") && err.contains("other"),
        "{err}"
    );

    let renamed = tmp.path().join("renamed");
    let cfg = renamed.with_extension("toml");
    std::fs::write(
        &cfg,
        format!(
            "task = \"another\"\n[evaluator]\nbuiltin = {TASK:?}\n[pipeline]\nc_succ_rate = 0.9\n"
        ),
    )
    .unwrap();
    run_ok(
        manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(&renamed),
    );
    let out = manifam()
        .arg("compare")
        .arg(&a)
        .arg(&renamed)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("different task criteria"),
        "{}",
        text(&out.stderr)
    );
}

/// The worked example of docs/cli.md at quick settings: two designs of the 2-D hand (the side
/// fingers 115 mm, the default, and 105 mm) on task A. The design is stored with the run,
/// `eval` honours it, and `compare` accepts the two runs (same Ω and task, different hands)
/// with the ratio of their volumes.
#[test]
fn two_hand_designs_compare_on_task_a() {
    let tmp = tempfile::tempdir().unwrap();
    let common = "[evaluator]\nbuiltin = \"rotate2d-a\"\n[pipeline.volume]\nevaluations = 1000\n";
    let configs = [
        ("default", common.to_string()),
        (
            "short-finger",
            format!("{common}[hand]\nside_finger_length = 0.105\n"),
        ),
    ];
    let mut dirs = Vec::new();
    for (name, text) in &configs {
        let cfg = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let dir = tmp.path().join(name);
        run_ok(
            manifam()
                .arg("run")
                .arg(&cfg)
                .args(["--quick", "--seed", "1", "--quiet", "--out"])
                .arg(&dir),
        );
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        let hand = &summary["config"]["evaluator"]["builtin"]["hand"];
        if *name == "default" {
            assert!(hand.is_null(), "{hand}");
        } else {
            assert_eq!(hand["side_finger_length"], 0.105);
        }
        assert_eq!(summary["volume"]["evaluations"], 1000);
        let eval = run_ok(manifam().arg("eval").arg(&cfg).args(["--random", "40"]));
        dirs.push((dir, text_of_counts(&eval.stdout)));
    }
    assert_ne!(
        dirs[0].1, dirs[1].1,
        "eval ran both configs on the same hand"
    );
    let out = run_ok(manifam().arg("compare").arg(&dirs[0].0).arg(&dirs[1].0));
    let table = text(&out.stdout);
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(
        table.lines().nth(2).unwrap().contains("short-finger"),
        "{table}"
    );
}

/// The outcome counts of an `eval --random` answer, without its timings.
fn text_of_counts(stdout: &[u8]) -> String {
    let v: serde_json::Value = serde_json::from_slice(stdout).unwrap();
    format!("{} {}", v["successes"], v["labels"])
}

// ---- Concurrent candidates through the external pool ----

/// A config in `dir` for an external `command` on a 4-D Ω whose quick plan has rounds of
/// several candidates (k = 3, 5, 7), `evaluator` lines in `[evaluator]` and `pipeline` lines in
/// `[pipeline]`.
fn round_config(
    dir: &Path,
    name: &str,
    command: &[&str],
    evaluator: &str,
    pipeline: &str,
) -> PathBuf {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(
        &cfg,
        format!(
            "task = \"faults\"\nseed = 3\n[space]\nlower = [0.0, 0.0, 0.0, 0.0]\nupper = [1.0, 1.0, 1.0, 1.0]\n[evaluator]\ncommand = {command:?}\n{evaluator}\n[pipeline]\nc_succ_rate = 0.9\nk_set = [3, 5, 7]\n{pipeline}\n"
        ),
    )
    .unwrap();
    cfg
}

/// `manifam run CFG --quick --quiet` into `dir` with `args`; its output.
fn run_into(cfg: &Path, dir: &Path, args: &[&str]) -> Output {
    manifam()
        .arg("run")
        .arg(cfg)
        .args(["--quick", "--quiet"])
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap()
}

/// Pairs of requests with different keys that were at the workers at the same time, from the
/// log of `faults.py trace` (a line still being written is left out).
fn overlapping_keys(trace: &Path) -> usize {
    let spans: Vec<(String, f64, f64)> = std::fs::read_to_string(trace)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| {
            (
                v["key"].as_str().unwrap().to_string(),
                v["start"].as_f64().unwrap(),
                v["end"].as_f64().unwrap(),
            )
        })
        .collect();
    let mut n = 0;
    for (i, a) in spans.iter().enumerate() {
        for b in &spans[i + 1..] {
            n += (a.0 != b.0 && a.1 < b.2 && b.1 < a.2) as usize;
        }
    }
    n
}

#[test]
fn external_runs_give_the_same_files_whatever_the_concurrency_the_workers_and_the_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let command = ["python3", faults.as_str(), "ok"];
    let config = |name: &str, workers: usize, concurrency: &str| {
        round_config(
            tmp.path(),
            name,
            &command,
            &format!("workers = {workers}"),
            concurrency,
        )
    };
    let concurrent = config("c", 3, "");
    let base = tmp.path().join("base");
    let out = run_into(&concurrent, &base, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for (name, cfg, args) in [
        ("one_worker", &config("w1", 1, ""), &[][..]),
        (
            "one_at_a_time",
            &config("c1", 3, "concurrent_candidates = 1"),
            &[][..],
        ),
        ("threads1", &concurrent, &["--threads", "1"][..]),
        ("threads4", &concurrent, &["--threads", "4"][..]),
    ] {
        let dir = tmp.path().join(name);
        let out = run_into(cfg, &dir, args);
        assert!(out.status.success(), "{name}: {}", text(&out.stderr));
        same_outputs(&base, &dir);
    }
}

#[test]
fn batches_of_a_round_are_in_flight_at_once_in_the_external_pool() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let mut overlaps = Vec::new();
    for concurrency in [1, 6] {
        let trace = tmp.path().join(format!("trace{concurrency}.jsonl"));
        let cfg = round_config(
            tmp.path(),
            &format!("trace{concurrency}"),
            &["python3", &faults, "trace", trace.to_str().unwrap()],
            "workers = 3",
            &format!("concurrent_candidates = {concurrency}"),
        );
        let dir = tmp.path().join(format!("run{concurrency}"));
        let out = run_into(&cfg, &dir, &[]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        assert!(!std::fs::read_to_string(&trace).unwrap().is_empty());
        overlaps.push(overlapping_keys(&trace));
    }
    // One batch at a time: never two keys at the workers at once; the candidates of a round
    // together: batches of several candidates share the pool.
    assert_eq!(overlaps[0], 0, "one candidate at a time overlapped");
    assert!(overlaps[1] > 0, "no two batches were in flight at once");
}

#[test]
fn a_worker_killed_mid_batch_while_other_batches_are_in_flight_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let clean_cfg = round_config(
        tmp.path(),
        "clean",
        &["python3", &faults, "ok"],
        "workers = 3",
        "",
    );
    let clean = tmp.path().join("clean");
    assert!(run_into(&clean_cfg, &clean, &[]).status.success());
    let state = tmp.path().join("died");
    let cfg = round_config(
        tmp.path(),
        "die",
        &[
            "python3",
            &faults,
            "die-once",
            state.to_str().unwrap(),
            "variance_search/m4/k5",
        ],
        "workers = 3",
        "",
    );
    let dir = tmp.path().join("run");
    let out = run_into(&cfg, &dir, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(state.exists(), "a worker was killed");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(log.contains("retrying"), "{log}");
    assert_eq!(summary(&dir)["evaluator_errors"]["count"], 0);
    same_outputs(&clean, &dir);
}

#[test]
fn theta_that_crash_their_worker_during_a_round_are_recorded_or_stop_the_run_resumably() {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    // Record: the θ with θ₀ > 0.45 of every refine batch crash their worker; the run ends with
    // the same files at any concurrency.
    let poison = ["python3", faults.as_str(), "poison", "-", "refine"];
    let concurrent = round_config(tmp.path(), "rec6", &poison, "workers = 3\nretries = 0", "");
    let dirs = [tmp.path().join("rec6"), tmp.path().join("rec1")];
    let out = run_into(&concurrent, &dirs[0], &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = run_into(&concurrent, &dirs[1], &["--threads", "1"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    same_outputs(&dirs[0], &dirs[1]);
    let errors = summary(&dirs[0])["evaluator_errors"]["count"]
        .as_u64()
        .unwrap();
    assert!(errors > 0, "the refine batches met poison θ");
    let csv = std::fs::read_to_string(dirs[0].join("samples.csv")).unwrap();
    assert_eq!(
        csv.matches("evaluator_error").count() as u64,
        errors,
        "the errors are in samples.csv"
    );

    // Abort: the run stops with nothing recorded as an error; after the fix, resuming gives the
    // run that never met the fault.
    let flag = tmp.path().join("poisoned");
    let cfg = round_config(
        tmp.path(),
        "abort",
        &[
            "python3",
            &faults,
            "poison",
            flag.to_str().unwrap(),
            "refine",
        ],
        "workers = 3\nretries = 0\non_error = \"abort\"",
        "",
    );
    let clean = tmp.path().join("clean");
    assert!(run_into(&cfg, &clean, &[]).status.success());
    std::fs::write(&flag, "").unwrap();
    let dir = tmp.path().join("abort");
    let out = run_into(&cfg, &dir, &[]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("on_error = \"abort\""), "{err}");
    assert!(!dir.join("model.json").exists());
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    let (rows, errors): (i64, i64) = conn
        .query_row(
            "SELECT COUNT(*), COALESCE(SUM(label = 'evaluator_error'), 0) FROM evaluations",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    drop(conn);
    assert!(rows > 0, "step 1 is kept");
    assert_eq!(errors, 0, "nothing is recorded as evaluator_error");
    std::fs::remove_file(&flag).unwrap();
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    same_outputs(&clean, &dir);
}

#[test]
fn a_driver_killed_while_batches_of_a_round_are_in_flight_leaves_no_worker_and_resumes_to_the_same_files(
) {
    let tmp = tempfile::tempdir().unwrap();
    let faults = fixture("faults.py");
    let clean_cfg = round_config(
        tmp.path(),
        "clean",
        &["python3", &faults, "ok"],
        "workers = 3",
        "",
    );
    let clean = tmp.path().join("clean");
    assert!(run_into(&clean_cfg, &clean, &[]).status.success());
    for signal in ["KILL", "TERM"] {
        // The trace file's path, in every worker's command line, counts the workers.
        let trace = tmp.path().join(format!("in-flight-{signal}.jsonl"));
        let cfg = round_config(
            tmp.path(),
            &format!("sig{signal}"),
            &["python3", &faults, "trace", trace.to_str().unwrap()],
            "workers = 3",
            "",
        );
        let marker = trace.to_string_lossy().into_owned();
        let dir = tmp.path().join(format!("run{signal}"));
        let mut child = manifam()
            .arg("run")
            .arg(&cfg)
            .args(["--quick", "--quiet", "--out"])
            .arg(&dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
        while overlapping_keys(&trace) == 0 {
            assert!(
                std::time::Instant::now() < deadline,
                "no two batches were ever in flight at once"
            );
            assert!(child.try_wait().unwrap().is_none(), "the run ended first");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let status = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        assert!(!child.wait().unwrap().success());
        assert_eq!(
            poll_processes(&marker, |n| n == 0),
            0,
            "SIG{signal} during a round left workers behind"
        );
        let out = manifam().arg("resume").arg(&dir).output().unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        same_outputs(&clean, &dir);
    }
}
