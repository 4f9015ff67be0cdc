//! External evaluators: the protocol, its faults, and the seeds the requests carry.

use super::*;
use manifam::family::Family;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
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
