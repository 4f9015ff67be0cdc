//! The scene has more than one family of successful strategies for task A: two successes whose
//! left tips end in different regions of the paper's slice (θ[6], θ[7]), and whose straight
//! connection leaves the success set. `examples/families.rs` measures the same over thousands
//! of successes (docs/hand2d.md, "Families of strategies").
use manifam::{Evaluator, Task};
use manifam_sim::tasks::{default_hand, Rotate2d};

/// The left finger curls down around the middle finger and lifts the rod's left end from the
/// side; its tip ends low, past the middle (p_l4 = (11, 19) mm).
const CONVENTIONAL: [f64; 16] = [
    -0.09378, 0.07229, 0.00421, 0.04874, 0.00319, 0.01059, 0.01105, 0.01882, 0.02854, 0.11446,
    0.09266, 0.02826, 0.09135, 0.03983, 0.05932, 0.08878,
];

/// The left finger leans straight across, high, pushing the middle finger over, and the rod
/// leans on the right finger (p_l4 = (16, 116) mm: the slice's top right).
const LEANING_ACROSS: [f64; 16] = [
    -0.00176, 0.08111, -0.02268, 0.06207, -0.03321, 0.09820, 0.01565, 0.11600, 0.08349, 0.06617,
    0.04157, 0.10308, 0.03232, 0.04284, 0.05774, 0.00547,
];

#[test]
fn task_a_has_two_families_that_no_straight_path_joins() {
    let task = Rotate2d::paper_tasks(default_hand()).swap_remove(0);
    assert_eq!(task.name(), "rotate2d-a");
    for theta in [&CONVENTIONAL, &LEANING_ACROSS] {
        assert!(
            task.evaluate(theta).success,
            "{theta:?} should rotate the rod into 18–54°"
        );
        assert!(task.space().contains(theta));
    }
    let failures: Vec<String> = (1..=7)
        .filter_map(|s| {
            let f = s as f64 / 8.0;
            let x: Vec<f64> = CONVENTIONAL
                .iter()
                .zip(&LEANING_ACROSS)
                .map(|(a, b)| a + f * (b - a))
                .collect();
            let o = task.evaluate(&x);
            (!o.success).then(|| format!("{f}: {:?}", o.label))
        })
        .collect();
    assert!(
        !failures.is_empty(),
        "every point between the two families succeeds: they are one family"
    );
}
