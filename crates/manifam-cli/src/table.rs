//! The table `manifam run` prints when a run ends.

use manifam::pipeline::RunResult;

/// The paper's Table 2 for this run, plus success rate and evaluations per candidate, and the winner.
pub fn table(result: &RunResult) -> String {
    let mut out =
        String::from("    m     k        r   squared distance   success rate   evaluations   \n");
    for (i, c) in result.candidates.iter().enumerate() {
        let sd = c
            .squared_distance
            .map(|x| format!("{x:.1}"))
            .unwrap_or_else(|| "-".into());
        let note = match (&c.discarded, result.best == Some(i)) {
            (_, true) => "  <- best".to_string(),
            (Some(reason), _) => format!("  discarded: {reason}"),
            _ => String::new(),
        };
        out.push_str(&format!(
            "{:5} {:5} {:8.3} {:>18} {:14.3} {:13}{note}\n",
            c.m, c.k, c.r, sd, c.success_rate, c.evaluations
        ));
    }
    match result.best {
        Some(i) => {
            let c = &result.candidates[i];
            out.push_str(&format!(
                "winner: m = {}, k = {}, r = {:.3}, success rate {:.3}\n",
                c.m, c.k, c.r, c.success_rate
            ));
            out.push_str(&fallbacks(&c.family));
        }
        None => match result.model_candidate() {
            Some(c) => out.push_str(&format!(
                "no candidate reached the target success rate; model.json holds the closest (target_met: false): m = {}, k = {}, r = {:.3}, success rate {:.3}\n",
                c.m, c.k, c.r, c.success_rate
            )),
            None => out.push_str("no candidate reached the target success rate\n"),
        },
    }
    out.push_str(&format!(
        "{} evaluations, {} successes\n",
        result.evaluations, result.successes
    ));
    out
}

/// The winner's strategies in fallback order with their validation counts, one line.
fn fallbacks(family: &manifam::family::Family) -> String {
    if family.strategies.is_empty() {
        return String::new();
    }
    let items: Vec<String> = family
        .fallback_order()
        .into_iter()
        .map(|i| {
            let t = family.strategies[i];
            format!("{i} ({}/{})", t.successes, t.samples)
        })
        .collect();
    format!(
        "strategies to try in turn (successes / validation samples): {}\n",
        items.join(", ")
    )
}
