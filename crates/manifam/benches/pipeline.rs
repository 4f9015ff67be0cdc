//! The whole pipeline on `ring6` with the default parameters, for the `paper` variant and the
//! default one, to set next to `scripts/paper_pipeline.py` (the paper variant in NumPy +
//! scikit-learn). Run: `cargo bench -p manifam --bench pipeline`.

use manifam::pipeline::{run, NoHooks, PipelineParams, Variant};
use manifam::testfns::ring6;
use manifam::Task;

fn main() {
    divan::main();
}

#[divan::bench(args = ["paper", "manifam"], sample_count = 5, sample_size = 1)]
fn ring6_default_params(bencher: divan::Bencher, variant: &str) {
    let task = ring6();
    let variant = if variant == "paper" {
        Variant::Paper
    } else {
        Variant::Manifam
    };
    let params = PipelineParams {
        variant,
        ..PipelineParams::default()
    };
    bencher.bench(|| {
        let res = run(task.space(), &task, &params, 1, task.name(), &mut NoHooks).unwrap();
        divan::black_box(res.evaluations)
    });
}
