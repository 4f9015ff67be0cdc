//! Worker processes of external evaluators: outages, poison θ, and what is left running.

use super::*;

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
