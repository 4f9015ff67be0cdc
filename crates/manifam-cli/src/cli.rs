//! Command-line arguments (clap).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Discover and model continuous families of successful manipulation actions
/// (Sun, King and Pollard 2021).
#[derive(Debug, Parser)]
#[command(name = "manifam", version, about, propagate_version = true)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Cmd,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// List the built-in tasks: name, dimension, what succeeds.
    Tasks,
    /// Run the whole pipeline end to end and write its outputs to --out.
    Run(RunArgs),
    /// Continue a run that was interrupted (killed, crashed), from its run store.
    Resume(ResumeArgs),
    /// Sample actions θ from a model file; CSV on stdout with the parameter names as header.
    Sample(SampleArgs),
    /// Evaluate one θ (--theta) or N stratified random θ (--random) and print JSON.
    Eval(EvalArgs),
    /// Render a rollout of θ as a PNG filmstrip or an animated GIF (by --out's extension).
    Render(RenderArgs),
    /// Write the HTML report of a finished run.
    Report(ReportArgs),
    /// Copy the readable batches of a damaged run store into a fresh one (then `resume`).
    Salvage(SalvageArgs),
    /// Compare the success volumes of two or more finished runs of the same task and Ω.
    Compare(CompareArgs),
}

/// `manifam compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Finished run directories; ratios are to the first.
    #[arg(value_name = "DIR", num_args = 2.., required = true)]
    pub dirs: Vec<PathBuf>,
    /// Also draw the volumes with their intervals as a PNG.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// `manifam salvage`.
#[derive(Debug, Args)]
pub struct SalvageArgs {
    /// The run directory whose `run.sqlite` is damaged.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}

/// Thread pool size.
#[derive(Debug, Args)]
pub struct Threads {
    /// Worker threads for in-process evaluation and numerics (default: all cores).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub threads: Option<u64>,
}

/// `manifam run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A built-in task name (see `manifam tasks`) or a TOML config file.
    #[arg(value_name = "TASK_OR_CONFIG")]
    pub target: String,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Run seed (default: the config's `seed`, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// A small, fast configuration for smoke tests and demos; keys of the config's pipeline table still apply on top.
    #[arg(long)]
    pub quick: bool,
    /// Start over in --out even if it holds a finished or different run (its outputs are replaced).
    #[arg(long)]
    pub force: bool,
    /// No progress bars, only status lines.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub threads: Threads,
}

/// `manifam resume`.
#[derive(Debug, Args)]
pub struct ResumeArgs {
    /// The run directory given to `manifam run --out`.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// No progress bars, only status lines.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub threads: Threads,
}

/// `manifam sample`.
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// A model file (`model.json` or a candidate).
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Number of actions.
    #[arg(short = 'n', value_name = "N")]
    pub n: usize,
    /// Sample only from strategy (Gaussian) I, 0-based.
    #[arg(long, value_name = "I")]
    pub strategy: Option<usize>,
    /// Seed of the sampler.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// `manifam eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A built-in task name or a TOML config file.
    #[arg(value_name = "TASK_OR_CONFIG")]
    pub target: String,
    /// One θ, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1,
        conflicts_with = "random",
        required_unless_present = "random"
    )]
    pub theta: Option<Vec<f64>>,
    /// Evaluate N θ from stratified (Latin hypercube) sampling of Ω and print statistics.
    #[arg(long, value_name = "N")]
    pub random: Option<usize>,
    /// Seed of the stratified sample.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub threads: Threads,
}

/// `manifam render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A built-in task that can render, or a TOML config of one (its `[hand]` is honoured).
    #[arg(value_name = "TASK_OR_CONFIG")]
    pub task: String,
    /// θ, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1,
        required = true
    )]
    pub theta: Vec<f64>,
    /// Output file: `.png` for a filmstrip, `.gif` for an animation.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// `manifam report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A finished run directory.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// The two θ dimensions (0-based) of the scatter slices, e.g. `6,7`, the paper's dimensions 7 and 8 counted from 1 (default: the task's).
    #[arg(long, value_name = "I,J", value_delimiter = ',', num_args = 1)]
    pub slice: Option<Vec<usize>>,
    /// Most fresh samples of the winner in each of Figure 3's model panels, rows 4 and 5 (default 1000; the paper draws 1000 in 2-D, 100 in 3-D).
    #[arg(long, value_name = "N")]
    pub model_samples: Option<usize>,
}
