"""Several batches in flight at once: candidates built concurrently through the callback, ask/tell
and DaskEvaluator give the outputs of candidates built one at a time, byte for byte.

The annulus task with a grid of three k: one round of three candidates (the quick line search
has one candidate per round in three dimensions)."""

import threading
import time

import numpy as np
import pytest

import annulus
import manifam
import manifam.dask
import rendezvous
from conftest import same_outputs

GRID = {**annulus.PARAMS, "search": "grid", "k_set": [3, 5, 7]}
ONE_AT_A_TIME = {**GRID, "concurrent_candidates": 1}


def grid_run(evaluate, out, params=GRID, **kw):
    return manifam.run(annulus.SPACE, evaluate, out, seed=annulus.SEED, params=params, quick=True,
                       task=annulus.TASK, progress=False, **kw)


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    """The grid run with its candidates built one after another, on one thread."""
    out = tmp_path_factory.mktemp("sequential") / "run"
    result = grid_run(annulus.evaluate, out, ONE_AT_A_TIME, threads=1)
    assert len(result.summary["candidates"]) == 3
    return out


def test_candidates_built_concurrently_give_the_run_built_one_at_a_time(sequential, tmp_path):
    grid_run(annulus.evaluate, tmp_path / "run")
    assert same_outputs(sequential, tmp_path / "run")


def test_the_callback_gets_batches_of_several_candidates_at_once(sequential, tmp_path):
    callback = rendezvous.Callback()
    grid_run(callback, tmp_path / "run")
    assert callback.waiter is not None and callback.overlapped.is_set(), (
        f"no other batch started while {callback.waiter} was out")
    assert callback.max_active >= 2
    assert same_outputs(sequential, tmp_path / "run")


def test_the_callback_gets_each_batch_key_and_its_seeds(tmp_path):
    seen = {}

    def evaluate(thetas, seeds, key):
        assert seeds.dtype == np.uint64 and seeds.shape == (len(thetas),)
        seen[key] = seeds.tolist()
        return annulus.evaluate(thetas)

    grid_run(evaluate, tmp_path / "a")
    again = {}

    def keys_only(thetas, **kw):
        again[kw["key"]] = kw["seeds"].tolist()
        return annulus.evaluate(thetas)

    grid_run(keys_only, tmp_path / "b", ONE_AT_A_TIME)
    assert len(seen) > 10 and any(k.startswith("refine/") for k in seen)
    assert seen == again, "keys and seeds do not depend on the concurrency"
    flat = [s for v in seen.values() for s in v]
    assert len(set(flat)) == len(flat) and max(flat) < 2**53


def test_ask_tell_told_in_a_shuffled_order_gives_the_callback_run(sequential, tmp_path):
    rng = np.random.default_rng(7)
    r = manifam.Run(annulus.SPACE, tmp_path / "run", annulus.SEED, GRID, quick=True,
                    task=annulus.TASK, progress=False)
    most = 0
    while not r.done:
        held = r.pending()
        # Gather what the other candidates ask for meanwhile, then tell all in a random order.
        while True:
            more = r.ask(timeout=0.3)
            if more is None:
                break
            held.append(more)
        most = max(most, len(held))
        for i in rng.permutation(len(held)):
            key, thetas = held[i]
            assert held[i].seeds.shape == (len(thetas),)
            r.tell(key, annulus.evaluate(thetas))
    assert most >= 2, "several batches waited for outcomes at once"
    r.result()
    assert same_outputs(sequential, tmp_path / "run")


def test_ask_tell_told_from_other_threads_gives_the_callback_run(sequential, tmp_path):
    """Each batch told by a thread of its own after a random delay, so tells come from several
    threads at once and out of order; the main thread only takes the batches as they come."""
    rng = np.random.default_rng(11)
    r = manifam.Run(annulus.SPACE, tmp_path / "run", annulus.SEED, GRID, quick=True,
                    task=annulus.TASK, progress=False)
    errors, tellers, keys = [], [], []

    def tell_later(batch, delay):
        try:
            time.sleep(delay)
            r.tell(batch.key, annulus.evaluate(batch.thetas))
        except BaseException as e:  # noqa: BLE001 - reported by the main thread
            errors.append(e)
            r.close()  # the batch stays untold: end batches() instead of waiting for it

    for batch in r.batches():
        keys.append(batch.key)
        tellers.append(threading.Thread(target=tell_later, args=(batch, rng.uniform(0, 0.05))))
        tellers[-1].start()
    for t in tellers:
        t.join(60)
    assert not errors, errors
    assert len(set(keys)) == len(keys) > 10, "batches() gives each batch once"
    r.result()
    assert same_outputs(sequential, tmp_path / "run")


def test_dask_evaluator_has_chunks_of_several_batches_on_the_cluster_at_once(sequential, client, tmp_path):
    folder = tmp_path / "marks"
    folder.mkdir()
    evaluate = manifam.dask.DaskEvaluator(client, rendezvous.Chunks(folder))
    grid_run(evaluate, tmp_path / "run")
    seen = (folder / "overlap").read_text()
    assert seen != "none", "no chunk of another batch ran while the first refine chunk waited"
    assert same_outputs(sequential, tmp_path / "run")
