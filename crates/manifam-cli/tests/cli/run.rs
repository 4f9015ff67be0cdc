//! `manifam run` and `manifam tasks`: the outputs of a run and what it refuses.

use super::*;
use manifam::family::Family;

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
