"""Evaluators that show whether batches are in flight at the same time, by waiting for it.

The first call (or Dask chunk) of a candidate-building batch ("refine/...") waits until a call of
another batch has started, up to WAIT_S; then both were in flight at once. One batch at a time, it
waits in vain and says so. The outcomes are annulus.evaluate's either way.
"""

import os
import threading
import time

import annulus

WAIT_S = 60.0


class Callback:
    """A callback for manifam.run that records which batches overlapped (in this process)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.active = set()
        self.max_active = 0
        self.waiter = None
        self.overlapped = threading.Event()

    def __call__(self, thetas, seeds, key):
        with self.lock:
            self.active.add(key)
            self.max_active = max(self.max_active, len(self.active))
            if len(self.active) > 1:
                self.overlapped.set()
            wait = self.waiter is None and key.startswith("refine/")
            if wait:
                self.waiter = key
        try:
            if wait:
                self.overlapped.wait(WAIT_S)
            return annulus.evaluate(thetas)
        finally:
            with self.lock:
                self.active.discard(key)


class Chunks:
    """A function for DaskEvaluator (it pickles: module and a directory) that leaves a file per
    batch key in `folder`; the first refine chunk waits for another batch's file and writes
    `overlap` with the key it saw (or "none")."""

    def __init__(self, folder):
        self.folder = str(folder)

    def __call__(self, thetas, seeds=None, key=None):
        if key is not None and key.startswith("refine/"):
            mine = key.replace("/", ".")
            open(os.path.join(self.folder, "key-" + mine), "a").close()
            try:
                fd = os.open(os.path.join(self.folder, "waiter"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                fd = None
            if fd is not None:
                os.close(fd)
                seen, deadline = "none", time.monotonic() + WAIT_S
                while time.monotonic() < deadline:
                    others = [f for f in os.listdir(self.folder) if f.startswith("key-") and f != "key-" + mine]
                    if others:
                        seen = others[0][4:]
                        break
                    time.sleep(0.05)
                with open(os.path.join(self.folder, "overlap"), "w") as f:
                    f.write(seen)
        return annulus.evaluate(thetas)
