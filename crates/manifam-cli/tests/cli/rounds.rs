//! Rounds of batches in flight at once in the external pool.

use super::*;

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
