//! Config files and command lines that are refused, with nothing written.

use super::*;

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
