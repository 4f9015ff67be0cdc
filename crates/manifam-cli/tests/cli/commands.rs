//! `sample`, `eval`, `render` and `compare`.

use super::*;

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
