//! Run configuration: a built-in task name or a TOML file, resolved into one [`RunConfig`].
//!
//! ```toml
//! task = "my-task"          # optional: the name shown in outputs
//! seed = 7                  # optional: the run seed (`--seed` wins)
//! [space]                   # optional with `builtin` (the task's Ω is used)
//! lower = [0.0, 0.0]
//! upper = [1.0, 1.0]
//! names = ["a", "b"]        # optional
//! [evaluator]
//! builtin = "ring6"         # or:
//! command = ["python3", "my_sim.py"]  # started in the config file's directory
//! workers = 4               # processes started for an external command (default 1)
//! chunk = 50                # most θ per request (default: each batch cut into `workers` chunks)
//! timeout_s = 60            # seconds allowed per batch (default 60, at most a year)
//! retries = 2               # retries of a failed batch (default 2)
//! max_reply_bytes = 16777216  # longest reply line accepted (default 16 MiB)
//! [pipeline]                # every hyper-parameter of the core, under the paper's names
//! c_succ_rate = 0.97
//! ```
//!
//! Unknown keys, missing required keys, wrong types and out-of-range values are refused with one
//! message naming the key, the value and what is allowed ([`crate::error::BadInput`], exit code 2).
//! So are values that would overflow later (a timeout past a year, bounds whose width is not a
//! finite number), parameter names that collide with `samples.csv`'s own columns, and a command
//! that does not exist or cannot be executed: all before anything is written.
//!
//! A command's program is resolved once, when the file is read: a program given with a `/` is
//! taken relative to the config file's directory, a bare name is looked up on `PATH`; the
//! resolved program and the config file's directory (the workers' working directory) are stored
//! with the run, so `manifam resume` works from any directory.

use crate::error::bad_input;
use crate::external::OnError;
use crate::tasks;
use anyhow::Result;
use manifam::pipeline::PipelineParams;
use manifam::ParamSpace;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Default number of external worker processes.
pub const DEFAULT_WORKERS: usize = 1;
/// Default time allowed for one batch of an external worker, in seconds.
pub const DEFAULT_TIMEOUT_S: f64 = 60.0;
/// Default number of retries of a failed external batch.
pub const DEFAULT_RETRIES: u32 = 2;
/// Longest time allowed for one batch, in seconds (a year): longer values would overflow.
pub const MAX_TIMEOUT_S: f64 = 365.0 * 86_400.0;
/// Largest `max_reply_bytes` accepted (1 GiB).
pub const MAX_REPLY_BYTES_LIMIT: usize = 1 << 30;
/// Largest `[evaluator] repeats` accepted.
pub const MAX_REPEATS: usize = 1_000;
/// The columns `samples.csv` has before the parameters; no parameter may take these names.
pub const SAMPLES_COLUMNS: [&str; 9] = [
    "stage",
    "m",
    "k",
    "iteration",
    "batch",
    "index",
    "success",
    "score",
    "label",
];

fn default_max_reply_bytes() -> usize {
    crate::external::DEFAULT_MAX_REPLY_BYTES
}

/// Where outcomes come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum EvaluatorSpec {
    /// A built-in task, by name (`manifam tasks` lists them).
    Builtin {
        /// The task's name.
        name: String,
        /// The config's `[hand]` table: fields of the 2-D hand's `HandParams` that differ from
        /// the defaults (2-D hand tasks only; absent: the default hand).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        hand: Option<serde_json::Map<String, serde_json::Value>>,
    },
    /// An external command speaking the JSON Lines protocol (see [`crate::external`]).
    Command {
        /// Program and arguments.
        command: Vec<String>,
        /// Processes started.
        workers: usize,
        /// Seconds allowed per batch.
        timeout_s: f64,
        /// Retries of a failed batch before its θ are recorded as `evaluator_error`.
        retries: u32,
        /// Working directory of the workers: the config file's directory (`None`: wherever
        /// manifam runs, for configs not read from a file).
        #[serde(default)]
        dir: Option<PathBuf>,
        /// Longest reply line accepted, in bytes.
        #[serde(default = "default_max_reply_bytes")]
        max_reply_bytes: usize,
        /// What a θ that fails alone after every retry does: recorded as `evaluator_error`
        /// (default, not written) or the run stops resumably.
        #[serde(default, skip_serializing_if = "OnError::is_record")]
        on_error: OnError,
        /// Most θ per request (`None`, not written: each batch is cut into one chunk per worker).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        chunk: Option<usize>,
    },
    /// A Python function given to `manifam.run` or a `manifam.Run` driven by ask/tell, which
    /// only Python can call: `manifam resume` refuses it and says to continue from Python.
    Python {
        /// The function's importable name (`module:function`), when it has one.
        #[serde(default)]
        function: Option<String>,
    },
}

/// A fully resolved run configuration: stored with the run and written to `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The task's name, shown in outputs and stored in model files.
    pub task: String,
    /// The parameter space Ω.
    pub space: ParamSpace,
    /// The evaluator.
    pub evaluator: EvaluatorSpec,
    /// The pipeline's hyper-parameters.
    pub pipeline: PipelineParams,
    /// The two θ dimensions to plot.
    pub slice_dims: (usize, usize),
}

/// A config together with the seed it names, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// The configuration.
    pub config: RunConfig,
    /// `seed` from the file, if given.
    pub seed: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    task: Option<String>,
    seed: Option<u64>,
    space: Option<RawSpace>,
    evaluator: RawEvaluator,
    pipeline: Option<toml::Table>,
    hand: Option<toml::Table>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpace {
    lower: Vec<f64>,
    upper: Vec<f64>,
    names: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvaluator {
    builtin: Option<String>,
    command: Option<Vec<String>>,
    workers: Option<i64>,
    timeout_s: Option<f64>,
    retries: Option<i64>,
    max_reply_bytes: Option<i64>,
    on_error: Option<String>,
    chunk: Option<i64>,
    repeats: Option<i64>,
}

/// The pipeline parameters for a run: [`PipelineParams::quick`] or the default, with `overrides`
/// (the `[pipeline]` table) on top, then validated for dimension `d`.
pub fn pipeline_params(
    overrides: Option<&toml::Table>,
    quick: bool,
    d: usize,
) -> Result<PipelineParams> {
    pipeline_params_for(None, overrides, quick, d)
}

/// As [`pipeline_params`], on the defaults of built-in task `task` when it has its own
/// ([`tasks::pipeline_defaults`]: the 3-D hand's target and budgets).
pub fn pipeline_params_for(
    task: Option<&str>,
    overrides: Option<&toml::Table>,
    quick: bool,
    d: usize,
) -> Result<PipelineParams> {
    let base = tasks::pipeline_defaults(task.unwrap_or(""), quick);
    let params = match overrides {
        None => base,
        Some(table) => {
            let mut value = serde_json::to_value(&base)?;
            let object = value
                .as_object_mut()
                .expect("PipelineParams serialises as an object");
            for (key, v) in table {
                if let toml::Value::Float(x) = v {
                    if !x.is_finite() {
                        return Err(bad_input(format!(
                            "config key pipeline.{key} = {x}: give a finite number"
                        )));
                    }
                }
                object.insert(key.clone(), serde_json::to_value(v)?);
            }
            serde_path_to_error::deserialize::<_, PipelineParams>(value).map_err(|e| {
                let path = e.path().to_string();
                let path = if path == "." {
                    String::new()
                } else {
                    format!(".{path}")
                };
                bad_input(format!("config key pipeline{path}: {}", e.inner()))
            })?
        }
    };
    params
        .validate(d)
        .map_err(|e| bad_input(format!("config section [pipeline]: {e}")))?;
    Ok(params)
}

/// The configuration for a built-in task run with default (or quick) parameters.
pub fn for_builtin(name: &str, quick: bool) -> Result<RunConfig> {
    let task = tasks::find(name)?;
    let space = task.space().clone();
    let pipeline = pipeline_params_for(Some(name), None, quick, space.dim())?;
    Ok(RunConfig {
        task: name.to_string(),
        slice_dims: task.slice_dims(),
        space,
        evaluator: EvaluatorSpec::Builtin {
            name: name.to_string(),
            hand: None,
        },
        pipeline,
    })
}

/// Reads and resolves a TOML config file. Every mistake is a [`crate::error::BadInput`].
pub fn load(path: &Path, quick: bool) -> Result<Resolved> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input(format!("cannot read config file {}: {e}", path.display())))?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".into());
    let in_file = |e: anyhow::Error| bad_input(format!("config file {}: {e}", path.display()));
    let mut resolved = parse(&text, &stem, quick).map_err(in_file)?;
    if let EvaluatorSpec::Command { command, dir, .. } = &mut resolved.config.evaluator {
        let base = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let base = base.canonicalize().map_err(|e| {
            in_file(anyhow::anyhow!(
                "cannot resolve its directory {}: {e}",
                base.display()
            ))
        })?;
        *command = resolve_command(command, &base).map_err(in_file)?;
        *dir = Some(base);
    }
    Ok(resolved)
}

fn is_executable_file(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// Resolves a command's program: with a `/`, relative to `base`; else on `PATH`. Refuses a
/// program that does not exist or cannot be executed.
pub fn resolve_command(command: &[String], base: &Path) -> Result<Vec<String>> {
    let given = &command[0];
    let program = if given.contains('/') {
        let p = base.join(given);
        if !is_executable_file(&p) {
            let why = if p.is_file() {
                "is not executable (chmod +x it, or put its interpreter first, e.g. [\"python3\", ...])"
            } else {
                "does not exist"
            };
            return Err(bad_input(format!(
                "config key evaluator.command: program {given:?} ({}) {why}",
                p.display()
            )));
        }
        p
    } else {
        std::env::var_os("PATH")
            .iter()
            .flat_map(std::env::split_paths)
            .map(|d| d.join(given))
            .find(|p| is_executable_file(p))
            .ok_or_else(|| {
                bad_input(format!(
                    "config key evaluator.command: program {given:?} is not found on PATH: give its path (relative to the config file's directory) or install it"
                ))
            })?
    };
    let mut out = command.to_vec();
    out[0] = program.to_string_lossy().into_owned();
    Ok(out)
}

/// Resolves the text of a config file; `default_task` names the task when the file does not.
pub fn parse(text: &str, default_task: &str, quick: bool) -> Result<Resolved> {
    let de = toml::Deserializer::parse(text)
        .map_err(|e| bad_input(e.to_string().trim_end().to_string()))?;
    let raw: RawConfig = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = inner.message().to_string();
        let at = if path == "." {
            String::new()
        } else {
            format!("config key {path}: ")
        };
        bad_input(format!("{at}{message}"))
    })?;

    if raw.hand.is_some() && raw.evaluator.builtin.is_none() {
        return Err(bad_input("config section [hand]: sets the built-in 2-D hand's parameters, so it needs `builtin = \"rotate2d-a\"` (or -b, -c) in [evaluator]; an external evaluator builds its own hand"));
    }
    let ev = raw.evaluator;
    let (evaluator, builtin_task) = match (ev.builtin, ev.command) {
        (Some(_), Some(_)) => {
            return Err(bad_input("config section [evaluator]: give either `builtin` or `command`, not both"))
        }
        (None, None) => {
            return Err(bad_input(
                "config section [evaluator]: missing key: give `builtin = \"name\"` or `command = [\"program\", ...]`",
            ))
        }
        (Some(name), None) => {
            for (key, given) in [("workers", ev.workers.is_some()), ("timeout_s", ev.timeout_s.is_some()), ("retries", ev.retries.is_some()), ("max_reply_bytes", ev.max_reply_bytes.is_some()), ("on_error", ev.on_error.is_some()), ("chunk", ev.chunk.is_some())] {
                if given {
                    return Err(bad_input(format!(
                        "config key evaluator.{key}: applies to an external `command` only, not to `builtin = {name:?}`"
                    )));
                }
            }
            let hand = match &raw.hand {
                None => None,
                Some(t) => match serde_json::to_value(t) {
                    Ok(serde_json::Value::Object(map)) => Some(map),
                    _ => return Err(bad_input("config section [hand]: must be a table of HandParams fields, e.g. side_finger_length = 0.09")),
                },
            };
            let task = tasks::find_with_hand(&name, hand.as_ref())?;
            (EvaluatorSpec::Builtin { name, hand }, Some(task))
        }
        (None, Some(command)) => {
            if command.is_empty() || command[0].is_empty() {
                return Err(bad_input("config key evaluator.command = []: give the program and its arguments, e.g. [\"python3\", \"sim.py\"]"));
            }
            let workers = match ev.workers {
                None => DEFAULT_WORKERS,
                Some(w) if (1..=1024).contains(&w) => w as usize,
                Some(w) => return Err(bad_input(format!("config key evaluator.workers = {w}: allowed are whole numbers from 1 to 1024"))),
            };
            let timeout_s = match ev.timeout_s {
                None => DEFAULT_TIMEOUT_S,
                Some(t) if t.is_finite() && t > 0.0 && t <= MAX_TIMEOUT_S => t,
                Some(t) => return Err(bad_input(format!("config key evaluator.timeout_s = {t}: allowed are positive seconds up to {MAX_TIMEOUT_S} (a year)"))),
            };
            let max_reply_bytes = match ev.max_reply_bytes {
                None => default_max_reply_bytes(),
                Some(b) if (1..=MAX_REPLY_BYTES_LIMIT as i64).contains(&b) => b as usize,
                Some(b) => return Err(bad_input(format!("config key evaluator.max_reply_bytes = {b}: allowed are whole numbers from 1 to {MAX_REPLY_BYTES_LIMIT}"))),
            };
            let retries = match ev.retries {
                None => DEFAULT_RETRIES,
                Some(r) if (0..=100).contains(&r) => r as u32,
                Some(r) => return Err(bad_input(format!("config key evaluator.retries = {r}: allowed are whole numbers from 0 to 100"))),
            };
            let on_error = match ev.on_error.as_deref() {
                None | Some("record") => OnError::Record,
                Some("abort") => OnError::Abort,
                Some(o) => return Err(bad_input(format!("config key evaluator.on_error = {o:?}: allowed are \"record\" (a θ that fails alone is recorded as evaluator_error) and \"abort\" (the run stops, resumably)"))),
            };
            let chunk = match ev.chunk {
                None => None,
                Some(c) if c >= 1 => Some(usize::try_from(c).unwrap_or(usize::MAX)),
                Some(c) => return Err(bad_input(format!("config key evaluator.chunk = {c}: allowed are whole numbers from 1 (the most θ sent in one request); leave it out to cut each batch into one chunk per worker"))),
            };
            (EvaluatorSpec::Command { command, workers, timeout_s, retries, dir: None, max_reply_bytes, on_error, chunk }, None)
        }
    };

    let space = match (raw.space, &builtin_task) {
        (Some(s), task) => {
            let space = ParamSpace::new(s.lower, s.upper, s.names)
                .map_err(|e| bad_input(format!("config section [space]: {e}")))?;
            check_space(&space)?;
            if let Some(task) = task {
                if task.space().dim() != space.dim() {
                    return Err(bad_input(format!(
                        "config section [space]: {} dimensions, but task {} has {}: give one bound per dimension of the task or omit [space]",
                        space.dim(),
                        task.name(),
                        task.space().dim()
                    )));
                }
            }
            space
        }
        (None, Some(task)) => task.space().clone(),
        (None, None) => return Err(bad_input(
            "config section [space]: missing: an external command needs `lower` and `upper` bounds",
        )),
    };

    let slice_dims = match &builtin_task {
        Some(t) => t.slice_dims(),
        None => (0, 1.min(space.dim() - 1)),
    };
    let task = match (raw.task, &builtin_task) {
        (Some(t), _) if t.trim().is_empty() => {
            return Err(bad_input("config key task = \"\": give a non-empty name"))
        }
        (Some(t), _) => t,
        (None, Some(b)) => b.name().to_string(),
        (None, None) => default_task.to_string(),
    };
    if raw
        .pipeline
        .as_ref()
        .is_some_and(|t| t.contains_key("repeats"))
    {
        return Err(bad_input("config key pipeline.repeats: set it in [evaluator] as `repeats = R` (each θ evaluated R times)"));
    }
    let builtin_name = builtin_task.as_ref().map(|t| t.name().to_string());
    let mut pipeline = pipeline_params_for(
        builtin_name.as_deref(),
        raw.pipeline.as_ref(),
        quick,
        space.dim(),
    )?;
    pipeline.repeats = match ev.repeats {
        None => 1,
        Some(r) if (1..=MAX_REPEATS as i64).contains(&r) => r as usize,
        Some(r) => return Err(bad_input(format!("config key evaluator.repeats = {r}: allowed are whole numbers from 1 (each θ once, the default) to {MAX_REPEATS}"))),
    };
    Ok(Resolved {
        config: RunConfig {
            task,
            space,
            evaluator,
            pipeline,
            slice_dims,
        },
        seed: raw.seed,
    })
}

/// Refuses what `ParamSpace` accepts but a run cannot use: a width `upper - lower` that is not a
/// finite number (every θ would be infinite), and names that `samples.csv` already uses.
fn check_space(space: &ParamSpace) -> Result<()> {
    for (i, (lo, hi)) in space.lower().iter().zip(space.upper()).enumerate() {
        if !(hi - lo).is_finite() {
            return Err(bad_input(format!(
                "config section [space]: dimension {i} ({}) runs from {lo} to {hi}, a width that overflows: give bounds whose difference is a finite number",
                space.names()[i]
            )));
        }
    }
    for name in space.names() {
        if SAMPLES_COLUMNS.contains(&name.as_str()) {
            return Err(bad_input(format!(
                "config key space.names: {name:?} is a column of samples.csv already ({}): rename the parameter",
                SAMPLES_COLUMNS.join(", ")
            )));
        }
    }
    Ok(())
}

/// Whether a TASK_OR_CONFIG argument names a config file rather than a built-in task.
pub fn is_config_path(arg: &str) -> bool {
    arg.ends_with(".toml") || Path::new(arg).is_file()
}

/// Resolves a TASK_OR_CONFIG argument.
pub fn resolve(arg: &str, quick: bool) -> Result<Resolved> {
    if is_config_path(arg) {
        load(Path::new(arg), quick)
    } else {
        Ok(Resolved {
            config: for_builtin(arg, quick)?,
            seed: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{exit_code, EXIT_BAD_INPUT};

    const EXTERNAL: &str = "[space]\nlower = [0.0, -1.0]\nupper = [1.0, 1.0]\n[evaluator]\ncommand = [\"python3\", \"sim.py\"]\n";

    fn err(text: &str) -> String {
        let e = parse(text, "t", true).unwrap_err();
        assert_eq!(exit_code(&e), EXIT_BAD_INPUT);
        e.to_string()
    }

    #[test]
    fn the_3d_tasks_run_on_their_own_defaults() {
        for quick in [false, true] {
            let own = tasks::rotate3d_pipeline(quick);
            for name in tasks::HAND3D_TASKS {
                let by_name = for_builtin(name, quick).unwrap().pipeline;
                assert_eq!(by_name, own, "{name}");
                assert_eq!(by_name.c_succ_rate, 0.90);
                let text = format!("[evaluator]\nbuiltin = \"{name}\"\n");
                assert_eq!(parse(&text, "t", quick).unwrap().config.pipeline, own);
            }
            // A [pipeline] table still overrides them, key by key.
            let text = "[evaluator]\nbuiltin = \"rotate3d\"\n[pipeline]\nn_refine = 200\n";
            let p = parse(text, "t", quick).unwrap().config.pipeline;
            assert_eq!(
                (p.n_refine, p.c_succ_rate, p.k_set.clone()),
                (200, 0.90, own.k_set)
            );
            // Other tasks keep the general defaults.
            let general = if quick {
                PipelineParams::quick()
            } else {
                PipelineParams::default()
            };
            assert_eq!(for_builtin("ring6", quick).unwrap().pipeline, general);
            assert_eq!(
                parse(EXTERNAL, "t", quick).unwrap().config.pipeline,
                general
            );
        }
    }

    #[test]
    fn external_config_gets_defaults() {
        let r = parse(EXTERNAL, "mysim", true).unwrap();
        assert_eq!(r.config.task, "mysim");
        assert_eq!(r.seed, None);
        assert_eq!(r.config.space.dim(), 2);
        assert_eq!(
            r.config.evaluator,
            EvaluatorSpec::Command {
                command: vec!["python3".into(), "sim.py".into()],
                workers: 1,
                timeout_s: 60.0,
                retries: 2,
                dir: None,
                max_reply_bytes: crate::external::DEFAULT_MAX_REPLY_BYTES,
                on_error: OnError::Record,
                chunk: None,
            }
        );
        assert_eq!(r.config.pipeline, PipelineParams::quick());
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = err(&format!("{EXTERNAL}workerz = 3\n"));
        assert!(e.contains("evaluator") && e.contains("workerz"), "{e}");
        let e = err(&format!("colour = 1\n{EXTERNAL}"));
        assert!(e.contains("colour"), "{e}");
        let e = err(&format!("{EXTERNAL}[pipeline]\nno_such_param = 1\n"));
        assert!(e.contains("no_such_param"), "{e}");
    }

    #[test]
    fn repeats_sets_the_evaluations_per_theta_for_every_evaluator() {
        let r = parse(&format!("{EXTERNAL}repeats = 4\n"), "t", true).unwrap();
        assert_eq!(r.config.pipeline.repeats, 4);
        let r = parse("[evaluator]\nbuiltin = \"ring6\"\nrepeats = 2\n", "t", true).unwrap();
        assert_eq!(r.config.pipeline.repeats, 2);
        assert!(serde_json::to_string(&r.config)
            .unwrap()
            .contains("\"repeats\":2"));
        let r = parse(EXTERNAL, "t", true).unwrap();
        assert_eq!(r.config.pipeline.repeats, 1);
        assert!(!serde_json::to_string(&r.config)
            .unwrap()
            .contains("repeats"));
        let e = err(&format!("{EXTERNAL}repeats = 0\n"));
        assert!(
            e.contains("evaluator.repeats = 0") && e.contains("from 1"),
            "{e}"
        );
        let e = err(&format!("{EXTERNAL}[pipeline]\nrepeats = 3\n"));
        assert!(
            e.contains("pipeline.repeats") && e.contains("[evaluator]"),
            "{e}"
        );
    }

    #[test]
    fn on_error_takes_record_or_abort_for_commands_only() {
        let e = err(&format!("{EXTERNAL}on_error = \"skip\"\n"));
        assert!(
            e.contains("evaluator.on_error") && e.contains("abort"),
            "{e}"
        );
        let e = err("[evaluator]\nbuiltin = \"ring6\"\non_error = \"abort\"\n");
        assert!(e.contains("evaluator.on_error"), "{e}");
        let r = parse(&format!("{EXTERNAL}on_error = \"abort\"\n"), "t", true).unwrap();
        let EvaluatorSpec::Command { on_error, .. } = r.config.evaluator else {
            panic!("a command")
        };
        assert_eq!(on_error, OnError::Abort);
        // The default is not written: stored configurations of earlier runs keep their bytes.
        let r = parse(EXTERNAL, "t", true).unwrap();
        assert!(!serde_json::to_string(&r.config)
            .unwrap()
            .contains("on_error"));
    }

    #[test]
    fn chunk_takes_a_whole_number_from_1_for_commands_only() {
        for bad in ["0", "-3"] {
            let e = err(&format!("{EXTERNAL}chunk = {bad}\n"));
            assert!(e.contains(&format!("evaluator.chunk = {bad}")), "{e}");
        }
        let e = err("[evaluator]\nbuiltin = \"ring6\"\nchunk = 5\n");
        assert!(e.contains("evaluator.chunk"), "{e}");
        let r = parse(&format!("{EXTERNAL}chunk = 50\n"), "t", true).unwrap();
        let EvaluatorSpec::Command { chunk, .. } = r.config.evaluator else {
            panic!("a command")
        };
        assert_eq!(chunk, Some(50));
        // Left out when not given: stored configurations of earlier runs keep their bytes.
        let r = parse(EXTERNAL, "t", true).unwrap();
        assert!(!serde_json::to_string(&r.config).unwrap().contains("chunk"));
    }

    #[test]
    fn wrong_types_are_named() {
        let e = err(
            "[space]\nlower = [0.0, \"a\"]\nupper = [1.0, 1.0]\n[evaluator]\ncommand = [\"x\"]\n",
        );
        assert!(e.contains("space.lower"), "{e}");
        let e = err(&format!("seed = \"seven\"\n{EXTERNAL}"));
        assert!(e.contains("seed") && e.contains("seven"), "{e}");
    }

    #[test]
    fn missing_required_keys_are_named() {
        let e = err("[evaluator]\ncommand = [\"x\"]\n");
        assert!(e.contains("[space]"), "{e}");
        let e = err("[space]\nlower = [0.0]\n[evaluator]\ncommand = [\"x\"]\n");
        assert!(e.contains("upper"), "{e}");
        let e = err("[space]\nlower = [0.0]\nupper = [1.0]\n");
        assert!(e.contains("evaluator"), "{e}");
        let e = err("[space]\nlower = [0.0]\nupper = [1.0]\n[evaluator]\n");
        assert!(e.contains("builtin") && e.contains("command"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_named() {
        let e = err(&format!("{EXTERNAL}workers = 0\n"));
        assert!(
            e.contains("evaluator.workers = 0") && e.contains("1 to 1024"),
            "{e}"
        );
        let e = err(&format!("{EXTERNAL}timeout_s = -1.0\n"));
        assert!(e.contains("timeout_s = -1"), "{e}");
        let e = err(&format!("{EXTERNAL}retries = -2\n"));
        assert!(e.contains("retries = -2"), "{e}");
        let e = err(&format!("{EXTERNAL}timeout_s = 2e19\n"));
        assert!(
            e.contains("timeout_s = 20000000000000000000") && e.contains("a year"),
            "{e}"
        );
        let e = err(&format!("{EXTERNAL}max_reply_bytes = 0\n"));
        assert!(e.contains("max_reply_bytes = 0"), "{e}");
        let e = err("[space]\nlower = [-1e308]\nupper = [1e308]\n[evaluator]\ncommand = [\"x\"]\n");
        assert!(e.contains("overflows"), "{e}");
        let e = err("[space]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\nnames = [\"a\", \"label\"]\n[evaluator]\ncommand = [\"x\"]\n");
        assert!(e.contains("\"label\" is a column of samples.csv"), "{e}");
        let e = err(&format!("{EXTERNAL}[pipeline]\nc_succ_rate = nan\n"));
        assert!(
            e.contains("pipeline.c_succ_rate = NaN") && e.contains("finite"),
            "{e}"
        );
        let e = err("[space]\nlower = [1.0]\nupper = [0.0]\n[evaluator]\ncommand = [\"x\"]\n");
        assert!(e.contains("[space]") && e.contains("lower bound 1"), "{e}");
    }

    #[test]
    fn syntax_errors_are_refused() {
        let e = err("[space\nlower = ");
        assert!(e.contains("line 1"), "{e}");
    }
}
