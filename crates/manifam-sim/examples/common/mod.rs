//! Shared by the examples: the scene from the environment, the tasks by letter.

// Every example compiles this module and uses only part of it.
#![allow(dead_code)]

use manifam_sim::hand2d::{Hand2d, HandParams};
use manifam_sim::tasks::Rotate2d;
use std::sync::Arc;

/// The default `HandParams` with the fields of the JSON object in `HAND` replaced (for example
/// `HAND='{"friction": 1.0}'`), so scene variants can be compared on the same θ. With `ROD=fit`
/// the rod is refitted to the changed geometry ([`HandParams::with_fitted_rod`]).
pub fn hand_params_from_env() -> HandParams {
    let mut v = serde_json::to_value(HandParams::default()).expect("params serialise");
    if let Ok(s) = std::env::var("HAND") {
        let o: serde_json::Value = serde_json::from_str(&s).expect("HAND must be a JSON object");
        for (k, x) in o.as_object().expect("HAND must be a JSON object") {
            assert!(v.get(k).is_some(), "unknown HandParams field {k}");
            v[k] = x.clone();
        }
    }
    let params: HandParams = serde_json::from_value(v).expect("valid HandParams");
    match std::env::var("ROD").as_deref() {
        Ok("fit") => params
            .with_fitted_rod()
            .expect("a rod fits the changed hand"),
        _ => params,
    }
}

/// The paper's task `a`, `b` or `c` (`rotate2d-a`, …) on `hand`.
pub fn paper_task(hand: Arc<Hand2d>, letter: &str) -> Rotate2d {
    Rotate2d::paper_tasks(hand)
        .into_iter()
        .find(|t| manifam::Task::name(t) == format!("rotate2d-{letter}"))
        .unwrap_or_else(|| panic!("TASK must be a, b or c, not {letter}"))
}
