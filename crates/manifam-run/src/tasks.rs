//! The built-in tasks: the core's test functions with known answers and the soft-hand simulators.

use crate::error::bad_input;
use anyhow::Result;
use manifam::Task;

/// Every built-in task, test functions first, in a fixed order.
pub fn builtin_tasks() -> Vec<Box<dyn Task>> {
    let mut tasks = manifam::testfns::builtin_tasks();
    tasks.extend(manifam_sim::tasks::builtin_tasks());
    tasks
}

/// The built-in task called `name`, or a [`crate::error::BadInput`] listing the names.
pub fn find(name: &str) -> Result<Box<dyn Task>> {
    let tasks = builtin_tasks();
    let names: Vec<String> = tasks.iter().map(|t| t.name().to_string()).collect();
    tasks.into_iter().find(|t| t.name() == name).ok_or_else(|| {
        bad_input(format!(
            "no built-in task {name:?}: choose one of {} (`manifam tasks` describes them), or give a config file ending in .toml",
            names.join(", ")
        ))
    })
}

/// The built-in task called `name` on the hand of a `[hand]` table (`None`: as [`find`]). Only
/// the 2-D hand tasks take a hand; a bad key or value is a [`crate::error::BadInput`].
pub fn find_with_hand(
    name: &str,
    hand: Option<&serde_json::Map<String, serde_json::Value>>,
) -> Result<Box<dyn Task>> {
    let Some(hand) = hand else {
        return find(name);
    };
    let task = find(name)?;
    match manifam_sim::tasks::rotate2d(name, Some(hand)) {
        Ok(Some(t)) => Ok(Box::new(t)),
        Ok(None) => Err(bad_input(format!(
            "config section [hand]: task {:?} does not run on the 2-D hand; [hand] applies to rotate2d-a, rotate2d-b and rotate2d-c",
            task.name()
        ))),
        Err(e) => Err(bad_input(format!("config section [hand]: {e}"))),
    }
}

/// One line per task: name, dimension, what succeeds.
pub fn listing() -> String {
    let tasks = builtin_tasks();
    let width = tasks.iter().map(|t| t.name().len()).max().unwrap_or(4);
    let mut out = String::new();
    for t in &tasks {
        out.push_str(&format!(
            "{:width$}  d={:<3} {}\n",
            t.name(),
            t.space().dim(),
            t.description()
        ));
    }
    out
}
