"""Evaluators that misbehave on purpose, imported by the Dask workers."""

import os
import signal

import annulus


class KillOnce:
    """The annulus evaluator that SIGKILLs its own worker process at the `at`-th call made on the
    whole cluster (calls are numbered by creating files exclusively, so exactly one call dies)."""

    def __init__(self, marker, at):
        self.marker = marker
        self.at = at

    def _call_number(self):
        i = 0
        while True:
            try:
                os.close(os.open(f"{self.marker}.{i}", os.O_CREAT | os.O_EXCL))
                return i
            except FileExistsError:
                i += 1

    def __call__(self, thetas):
        if self._call_number() == self.at:
            os.kill(os.getpid(), signal.SIGKILL)
        return annulus.evaluate(thetas)


def kill_on_poison(thetas):
    """The annulus evaluator, except that a chunk holding θ with x = 0.123 kills its worker."""
    if any(row[0] == 0.123 for row in thetas):
        os.kill(os.getpid(), signal.SIGKILL)
    return annulus.evaluate(thetas)


def echo_seeds(thetas, seeds=None, key=None):
    """Fails every θ, labelled with the batch's key and the θ's seed: what reached the worker."""
    return [{"success": False, "score": None, "label": f"{key}:{s}"} for s in seeds]
