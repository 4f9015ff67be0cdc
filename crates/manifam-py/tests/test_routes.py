"""One task, four routes (callback, ask/tell, DaskEvaluator, `manifam run` with the bridge): the same
model.json and samples.csv, byte for byte; and resume, from Python and from the command."""

import json
import sys
import threading

import numpy as np
import pytest

import annulus
import manifam
import manifam.dask
from conftest import annulus_run, run_cli, same_outputs


def test_the_reference_run_finds_a_model(reference):
    summary = json.loads((reference / "summary.json").read_text())
    assert summary["best"] is not None
    assert summary["task"] == annulus.TASK and summary["seed"] == annulus.SEED
    assert (reference / "samples.csv").read_text().startswith("stage,m,k,iteration,batch,index,success,score,label,x,y,z\n")


def test_ask_tell_gives_the_callback_run(reference, tmp_path):
    r = manifam.Run(annulus.SPACE, tmp_path / "run", annulus.SEED, annulus.PARAMS, quick=True,
                    task=annulus.TASK, progress=False)
    batches = 0
    while not r.done:
        key, thetas = r.ask()
        assert thetas.dtype == np.float64 and thetas.shape[1] == 3
        r.tell(key, annulus.evaluate(thetas))
        batches += 1
    result = r.result()
    assert batches > 10
    assert result.family is not None
    assert same_outputs(reference, tmp_path / "run")


def test_ask_tell_refuses_a_wrong_key_or_count(tmp_path):
    r = manifam.Run(annulus.SPACE, tmp_path / "run", annulus.SEED, annulus.PARAMS, quick=True, progress=False)
    key, thetas = r.ask()
    assert isinstance(key, str) and key.startswith("stratified/")
    # Step 1 has one batch out at a time: nothing new comes until it is told.
    assert r.ask(timeout=0.2) is None
    assert [b.key for b in r.pending()] == [key], "pending() lists the batch asked and not told"
    with pytest.raises(ValueError, match=r"for \d+ θ"):
        r.tell(key, np.ones(len(thetas) - 1, dtype=bool))
    with pytest.raises(RuntimeError, match="no such batch is waiting for outcomes; waiting: "):
        r.tell(key + "x", np.ones(len(thetas), dtype=bool))
    with pytest.raises(ValueError, match="timeout"):
        r.ask(timeout=-1)
    r.close()
    assert r.done


def test_another_thread_reads_done_while_the_run_waits(reference, tmp_path):
    r = manifam.Run(annulus.SPACE, tmp_path / "run", annulus.SEED, annulus.PARAMS, quick=True,
                    task=annulus.TASK, progress=False)
    stop, reads = threading.Event(), []

    def poll():
        while not stop.is_set():
            reads.append(r.done)

    t = threading.Thread(target=poll)
    t.start()
    while not r.done:
        key, thetas = r.ask()
        r.tell(key, annulus.evaluate(thetas))
    stop.set()
    t.join(10)
    assert not t.is_alive() and False in reads
    r.result()
    assert same_outputs(reference, tmp_path / "run")


def test_dask_evaluator_gives_the_callback_run(reference, client, tmp_path):
    evaluate = manifam.dask.DaskEvaluator(client, annulus.evaluate)
    annulus_run(evaluate, tmp_path / "run")
    assert same_outputs(reference, tmp_path / "run")


def test_dask_evaluator_with_small_chunks_gives_the_same_outcomes(client):
    rng = np.random.default_rng(0)
    thetas = rng.uniform(-1, 1, size=(50, 3))
    assert manifam.dask.DaskEvaluator(client, annulus.evaluate, chunk=7)(thetas) == annulus.evaluate(thetas)


def bridge_config(path, extra=""):
    command = [sys.executable, "-m", "manifam.dask", "--local", "2", "--",
               sys.executable, "-m", "manifam.worker", "annulus:evaluate"]
    path.write_text(
        f'task = "{annulus.TASK}"\nseed = {annulus.SEED}\n'
        '[space]\nlower = [-1.0, -1.0, -1.0]\nupper = [1.0, 1.0, 1.0]\nnames = ["x", "y", "z"]\n'
        f"[evaluator]\ncommand = {json.dumps(command)}\ntimeout_s = 120\n"
        f"[pipeline]\nc_succ_rate = {annulus.PARAMS['c_succ_rate']}\n{extra}"
    )
    return path


def test_the_command_with_the_dask_bridge_gives_the_callback_run(reference, tmp_path):
    config = bridge_config(tmp_path / "annulus.toml")
    run_cli("run", config, "--quick", "--quiet", "--out", tmp_path / "run", timeout=600)
    assert same_outputs(reference, tmp_path / "run")
    assert "evaluator_error" not in (tmp_path / "run" / "samples.csv").read_text()


class StopAfter:
    """The annulus evaluator that raises KeyboardInterrupt (what Ctrl-C does) at call `n`."""

    def __init__(self, n):
        self.n, self.calls = n, 0

    def __call__(self, thetas):
        self.calls += 1
        if self.calls == self.n:
            raise KeyboardInterrupt
        return annulus.evaluate(thetas)


def test_ctrl_c_stops_the_run_and_calling_again_resumes_it(reference, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        annulus_run(StopAfter(12), out)
    assert not (out / "model.json").exists()
    stopped = (out / "samples.csv").exists()
    assert not stopped, "a stopped run writes no outputs"
    counted = StopAfter(0)
    annulus_run(counted, out)
    assert 0 < counted.calls < 28, "batches told before the stop are not asked again"
    assert same_outputs(reference, out)


def test_manifam_resume_continues_a_run_begun_in_python(reference, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        # StopAfter has no importable name, so the run records the function it wraps.
        annulus_run(StopAfter(9), out, command=annulus.COMMAND)
    run_cli("resume", out, "--quiet", timeout=300)
    assert same_outputs(reference, out)


def test_an_importable_function_is_what_resume_starts(reference, tmp_path):
    annulus_run(annulus.evaluate, tmp_path / "run")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["config"]["evaluator"]["command"]["command"] == annulus.COMMAND


def test_a_finished_run_is_not_run_again(reference):
    with pytest.raises(ValueError, match="already holds a finished run"):
        annulus_run(annulus.evaluate, reference)


def test_a_builtin_task_through_python_equals_the_command(tmp_path):
    task = manifam.task("regions12")
    manifam.run(task.space, task.evaluate, tmp_path / "py", seed=0, quick=True, progress=False)
    run_cli("run", "regions12", "--quick", "--quiet", "--seed", 0, "--out", tmp_path / "cli")
    assert same_outputs(tmp_path / "py", tmp_path / "cli")
    py = json.loads((tmp_path / "py" / "summary.json").read_text())
    cli = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert py["config"] == cli["config"], "the same run: `manifam resume` would continue either"
