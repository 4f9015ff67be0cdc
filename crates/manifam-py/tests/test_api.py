"""The package's objects: spaces, built-in tasks, family files, the installed command."""

import csv
import io
import pickle

import numpy as np
import pytest

import manifam
from conftest import run_cli


def test_a_space_checks_its_bounds():
    s = manifam.Space([0, -1], [1, 1], names=["a", "b"])
    assert s.dim == 2 and s.names == ["a", "b"]
    assert np.array_equal(s.lower, [0.0, -1.0]) and s.contains([0.5, 0.0]) and not s.contains([2.0, 0.0])
    assert manifam.Space([0, 0], [1, 1]).names == ["theta0", "theta1"]
    assert pickle.loads(pickle.dumps(s)) == s
    with pytest.raises(ValueError, match="lower bound"):
        manifam.Space([1.0], [0.0])
    with pytest.raises(ValueError):
        manifam.Space([0.0, 0.0], [1.0])


def test_tasks_are_the_commands_tasks():
    names = [t.name for t in manifam.tasks()]
    listing = run_cli("tasks").stdout
    assert names == [line.split()[0] for line in listing.splitlines()]
    with pytest.raises(ValueError, match="no built-in task"):
        manifam.task("no-such-task")


def test_a_task_evaluates_a_batch_like_manifam_eval():
    t = manifam.task("regions12")
    x = np.full((3, t.space.dim), 0.5)
    x[1] = t.space.upper + 1.0
    out = t.evaluate(x)
    assert len(out) == 3 and out[1] == {"success": False, "score": None, "label": "out_of_bounds"}
    cli = run_cli("eval", "regions12", "--theta", ",".join(map(repr, x[0].tolist()))).stdout
    assert cli.strip().startswith('{"success":' + ("true" if out[0]["success"] else "false"))
    assert pickle.loads(pickle.dumps(t)).name == "regions12"
    with pytest.raises(ValueError, match="columns"):
        t.evaluate(np.zeros((2, 3)))


@pytest.fixture(scope="module")
def family(reference):
    return manifam.Family.load(reference / "model.json")


def cli_sample(model, n, seed, strategy=None):
    args = ["sample", model, "-n", n, "--seed", seed] + ([] if strategy is None else ["--strategy", strategy])
    rows = list(csv.reader(io.StringIO(run_cli(*args).stdout)))
    return rows[0], np.array(rows[1:], dtype=float)


def test_sample_gives_the_numbers_of_manifam_sample(family, reference):
    x, which = family.sample(200, seed=5)
    names, expected = cli_sample(reference / "model.json", 200, 5)
    assert names == family.names
    assert np.array_equal(x, expected), "bit for bit"
    assert which.shape == (200,) and set(which) <= set(range(family.k))
    xs, ws = family.sample(50, seed=2, strategy=1)
    assert np.array_equal(xs, cli_sample(reference / "model.json", 50, 2, strategy=1)[1])
    assert set(ws) == {1}
    with pytest.raises(ValueError, match="strategy"):
        family.sample(1, strategy=family.k)


def test_the_family_classifies_and_scores_its_own_samples(family):
    x, which = family.sample(2000, seed=1)
    agree = np.mean(family.predict(x) == which)
    assert agree > 0.8, agree
    inside, outside = family.score_samples(x), family.score_samples(x + 5.0)
    assert np.all(np.isfinite(inside)) and np.median(inside) > np.median(outside) + 10


def test_the_family_exposes_its_gaussians_in_omega(family):
    k, d = family.k, family.dim
    assert family.weights.shape == (k,) and abs(family.weights.sum() - 1) < 1e-12
    assert family.means.shape == (k, d) and family.covariances.shape == (k, d, d)
    for i in range(k):
        x, _ = family.sample(4000, seed=i, strategy=i)
        assert np.allclose(x.mean(axis=0), family.means[i], atol=0.05)
        assert np.allclose(np.cov(x.T), family.covariances[i], atol=0.02)
    assert 0 < family.variance_scale <= 1
    assert sorted(family.fallback_order()) == list(range(k))
    assert [s["samples"] > 0 for s in family.strategies] == [True] * k


def test_a_family_pickles_through_its_json(family):
    back = pickle.loads(pickle.dumps(family))
    assert back.to_json() == family.to_json()
    assert np.array_equal(back.sample(10, seed=3)[0], family.sample(10, seed=3)[0])


def test_a_bad_model_file_is_refused(tmp_path):
    bad = tmp_path / "model.json"
    bad.write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="model.json"):
        manifam.Family.load(bad)
    with pytest.raises(OSError):
        manifam.Family.load(tmp_path / "missing.json")


def test_the_installed_command_exits_like_the_binary(tmp_path):
    assert run_cli("run", "no-such-task", "--out", tmp_path, check=False).returncode == 2
    assert run_cli("--version").stdout.startswith("manifam ")
