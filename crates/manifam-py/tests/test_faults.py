"""Faults: a failing Python evaluator, a Dask worker killed mid-batch, a θ that always kills its
worker, and Ctrl-C (a real SIGINT) in a running script."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np

import annulus
import crashy
import manifam.dask
from conftest import annulus_run, same_outputs


class FailingCalls:
    """The annulus evaluator that raises at the given call numbers (1-based)."""

    def __init__(self, failing):
        self.failing, self.calls = set(failing), 0

    def __call__(self, thetas):
        self.calls += 1
        if self.calls in self.failing:
            raise RuntimeError(f"simulator crashed at call {self.calls}")
        return annulus.evaluate(thetas)


def labels_by_batch(out):
    rows = list(csv.DictReader(open(out / "samples.csv")))
    batches = {}
    for r in rows:
        batches.setdefault((r["stage"], r["m"], r["k"], r["iteration"], r["batch"]), []).append(r["label"])
    return list(batches.values())


def test_an_exception_is_retried_and_a_retry_that_succeeds_changes_nothing(reference, tmp_path):
    annulus_run(FailingCalls({2, 5}), tmp_path / "run")
    assert same_outputs(reference, tmp_path / "run")
    log = (tmp_path / "run" / "run.log").read_text()
    assert "RuntimeError: simulator crashed at call 2; retrying (1 of 2 retries)" in log


def test_an_exception_on_every_retry_records_the_batch_as_evaluator_error(tmp_path):
    # Calls 2, 3 and 4 are the second batch and its two retries.
    result = annulus_run(FailingCalls({2, 3, 4}), tmp_path / "run")
    batches = labels_by_batch(tmp_path / "run")
    assert set(batches[1]) == {"evaluator_error"}
    assert "evaluator_error" not in batches[0] and "evaluator_error" not in batches[2]
    assert "giving up" in (tmp_path / "run" / "run.log").read_text()
    assert result.summary["evaluations"] > 0, "the run went on"


def test_a_wrong_number_of_outcomes_counts_as_a_failure(reference, tmp_path):
    calls = []

    def short_once(thetas):
        calls.append(len(thetas))
        out = annulus.evaluate(thetas)
        return out[:-1] if len(calls) == 3 else out

    annulus_run(short_once, tmp_path / "run")
    assert same_outputs(reference, tmp_path / "run")


def test_a_worker_killed_mid_batch_changes_nothing(reference, client, tmp_path):
    evaluate = manifam.dask.DaskEvaluator(client, crashy.KillOnce(str(tmp_path / "call"), at=9))
    annulus_run(evaluate, tmp_path / "run")
    assert (tmp_path / "call.9").exists(), "the ninth call ran, and killed its worker"
    assert same_outputs(reference, tmp_path / "run")


def test_a_theta_that_always_kills_its_worker_is_an_evaluator_error(client):
    thetas = np.array([[0.6, 0.0, 0.3], [0.123, 0.5, 0.0], [0.0, 0.6, 0.0], [0.9, 0.9, 0.9]])
    outcomes = manifam.dask.DaskEvaluator(client, crashy.kill_on_poison, chunk=2)(thetas)
    expected = annulus.evaluate(thetas)
    assert outcomes[1] == {"success": False, "score": None, "label": "evaluator_error"}
    assert [outcomes[i] for i in (0, 2, 3)] == [expected[i] for i in (0, 2, 3)]
    # The cluster recovers: both workers are back. A nanny restarts its worker within seconds on
    # an idle machine; the generous limit is for loaded CI machines and costs nothing when it passes.
    deadline = time.time() + 240
    while len(client.nthreads()) < 2 and time.time() < deadline:
        time.sleep(0.2)
    assert len(client.nthreads()) == 2


SCRIPT = """
import sys, time
sys.path.insert(0, {here!r})
import annulus, manifam
def slow(thetas):
    print("batch", flush=True)
    time.sleep(0.2)
    return annulus.evaluate(thetas)
manifam.run(annulus.SPACE, slow, {out!r}, seed=annulus.SEED, params=annulus.PARAMS, quick=True,
            task=annulus.TASK, progress=False, command=annulus.COMMAND)
"""


def test_sigint_stops_a_running_script_and_the_run_resumes(reference, tmp_path):
    out = tmp_path / "run"
    script = SCRIPT.format(here=os.path.dirname(__file__), out=str(out))
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(4):
        assert p.stdout.readline() == "batch\n"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err
    assert not (out / "model.json").exists()
    annulus_run(annulus.evaluate, out, command=annulus.COMMAND)
    assert same_outputs(reference, out)


def test_with_on_error_abort_a_batch_that_fails_every_retry_stops_the_run_resumably(reference, tmp_path):
    out = tmp_path / "run"
    try:
        annulus_run(FailingCalls({2, 3, 4}), out, command=annulus.COMMAND, on_error="abort")
    except RuntimeError as e:
        assert "simulator crashed" in str(e)
    else:
        raise AssertionError("the run went on")
    assert not (out / "model.json").exists()
    assert 'on_error="abort"' in (out / "run.log").read_text()
    # Fixed, the run continues where it stopped and ends as the reference.
    annulus_run(annulus.evaluate, out, command=annulus.COMMAND, on_error="abort")
    assert same_outputs(reference, out)


def test_dask_evaluator_with_on_error_abort_raises_at_a_theta_that_kills_its_worker(client):
    thetas = np.array([[0.6, 0.0, 0.3], [0.123, 0.5, 0.0]])
    evaluate = manifam.dask.DaskEvaluator(client, crashy.kill_on_poison, chunk=2, on_error="abort")
    try:
        evaluate(thetas)
    except RuntimeError as e:
        assert "abort" in str(e)
    else:
        raise AssertionError("the poison θ was recorded")


def test_dask_evaluator_passes_each_chunk_its_seeds_and_the_batch_key(client):
    thetas = np.zeros((5, 3))
    outcomes = manifam.dask.DaskEvaluator(client, crashy.echo_seeds, chunk=2)(
        thetas, seeds=[11, 12, 13, 14, 15], key="refine/m2/k3/i0/b1")
    assert [o["label"] for o in outcomes] == [f"refine/m2/k3/i0/b1:{s}" for s in range(11, 16)]
