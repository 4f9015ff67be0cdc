"""Shared fixtures: the reference run of the annulus task, and one 2-worker LocalCluster."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
# Dask's worker processes, the bridge and `python3 -m manifam.worker` import the test modules.
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")]))

import annulus  # noqa: E402

import manifam  # noqa: E402


def manifam_command():
    """The `manifam` command installed with the package, next to this interpreter."""
    exe = Path(sys.executable).parent / "manifam"
    return str(exe) if exe.exists() else shutil.which("manifam")


def run_cli(*args, check=True, **kw):
    p = subprocess.run([manifam_command(), *map(str, args)], capture_output=True, text=True, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"manifam {' '.join(map(str, args))} exited {p.returncode}:\n{p.stderr}")
    return p


def annulus_run(evaluate, out, **kw):
    return manifam.run(annulus.SPACE, evaluate, out, seed=annulus.SEED, params=annulus.PARAMS,
                       quick=True, task=annulus.TASK, progress=False, **kw)


def same_outputs(a, b):
    """Whether two run directories hold byte-identical model.json and samples.csv."""
    return all((Path(a) / f).read_bytes() == (Path(b) / f).read_bytes() for f in ("model.json", "samples.csv"))


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The annulus run through the Python callback: what every other route must reproduce."""
    out = tmp_path_factory.mktemp("reference") / "run"
    annulus_run(annulus.evaluate, out)
    return out


@pytest.fixture(scope="session")
def client():
    import dask
    from distributed import Client, LocalCluster

    # One resubmission after a worker dies, not three: the crash tests stay quick.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=None, processes=True)
        c = Client(cluster)
        yield c
        c.close()
        cluster.close()
