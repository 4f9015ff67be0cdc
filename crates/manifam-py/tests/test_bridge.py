"""The bridge `python -m manifam.dask` on its own: the protocol, and no process left behind."""

import json
import os
import subprocess
import sys
import time

import numpy as np

import annulus


def descendants(pid):
    """Every living process below `pid`, from /proc."""
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    found, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            found.append(c)
            todo.append(c)
    return found


def alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_the_bridge_answers_in_order_and_leaves_no_process_when_stdin_closes():
    bridge = subprocess.Popen(
        [sys.executable, "-m", "manifam.dask", "--local", "2", "--chunk", "3", "--",
         sys.executable, "-m", "manifam.worker", "annulus:evaluate"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    thetas = np.random.default_rng(1).uniform(-1, 1, size=(20, 3))
    bridge.stdin.write(json.dumps({"batch": 41, "thetas": thetas.tolist()}) + "\n")
    bridge.stdin.flush()
    reply = json.loads(bridge.stdout.readline())
    assert reply == {"batch": 41, "outcomes": annulus.evaluate(thetas)}
    below = descendants(bridge.pid)
    workers = [p for p in below if "manifam.worker" in open(f"/proc/{p}/cmdline").read()]
    assert len(workers) >= 1, "each Dask worker that ran a chunk keeps one command process"
    bridge.stdin.close()
    assert bridge.wait(timeout=60) == 0
    deadline = time.time() + 30
    while any(alive(p) for p in below) and time.time() < deadline:
        time.sleep(0.1)
    assert not [p for p in below if alive(p)], "no process outlives the bridge"


def test_the_bridge_uses_a_running_scheduler(client):
    bridge = subprocess.Popen(
        [sys.executable, "-m", "manifam.dask", "--scheduler", client.scheduler.address, "--",
         sys.executable, "-m", "manifam.worker", "annulus:evaluate"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    thetas = np.random.default_rng(2).uniform(-1, 1, size=(9, 3))
    for batch in (0, 1):
        bridge.stdin.write(json.dumps({"batch": batch, "thetas": thetas.tolist()}) + "\n")
        bridge.stdin.flush()
        assert json.loads(bridge.stdout.readline()) == {"batch": batch, "outcomes": annulus.evaluate(thetas)}
    bridge.stdin.close()
    assert bridge.wait(timeout=60) == 0
    assert len(client.nthreads()) == 2, "the cluster it did not start is left running"


def test_the_bridge_passes_each_requests_key_and_seeds_to_the_workers_command(client):
    bridge = subprocess.Popen(
        [sys.executable, "-m", "manifam.dask", "--scheduler", client.scheduler.address, "--chunk", "2",
         "--", sys.executable, "-m", "manifam.worker", "crashy:echo_seeds"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    thetas = np.random.default_rng(3).uniform(-1, 1, size=(5, 3))
    seeds = [2**53 - 1, 7, 123456789012345, 0, 42]
    for batch, key in ((3, "refine/m2/k3/i0/b1"), (4, "validate/m2/k3/i0/b0")):
        bridge.stdin.write(json.dumps({"batch": batch, "key": key, "thetas": thetas.tolist(),
                                       "seeds": seeds}) + "\n")
        bridge.stdin.flush()
        reply = json.loads(bridge.stdout.readline())
        assert reply["batch"] == batch
        assert [o["label"] for o in reply["outcomes"]] == [f"{key}:{s}" for s in seeds]
    bridge.stdin.close()
    assert bridge.wait(timeout=60) == 0
