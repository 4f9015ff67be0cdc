//! Runs of manifam, shared by the `manifam` command and the Python package: the run
//! configuration, the run directory and its lock, the crash-safe run store and resume, external
//! evaluators speaking JSON Lines, and the run directory's files.
//!
//! Data flow of a run: [`config`] resolves a task name or TOML file into a
//! [`config::RunConfig`]; [`evaluator`] starts the evaluator it names (a built-in [`tasks`] entry
//! or an [`external`] command); [`run`] opens the run directory ([`lock`], [`store`]) and runs
//! the core pipeline inside a rayon pool with [`hooks::StoreHooks`], which serve stored batches,
//! record new ones and feed [`progress`]; [`output`] then writes the run directory.
#![warn(missing_docs)]

pub mod config;
pub mod dir;
pub mod error;
pub mod evaluator;
pub mod external;
pub mod hooks;
pub mod lock;
pub mod log;
pub mod output;
pub mod progress;
pub mod protocol;
pub mod run;
pub mod store;
pub mod summary;
pub mod tasks;
pub mod timing;
