"""A JSON Lines command as a function Dask workers call: each worker process keeps one long-lived
process of the command (a simulator scene loads once per worker; a crash kills only that process,
which is restarted at the next call)."""

import json
import subprocess
import threading

_processes = {}
_lock = threading.Lock()


class _Process:
    def __init__(self, command):
        self.proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, bufsize=1)
        self.lock = threading.Lock()
        self.batch = 0

    def request(self, thetas, seeds=None, key=None):
        self.batch += 1
        request = {"batch": self.batch, "thetas": thetas}
        if seeds is not None:
            request.update(key=key, seeds=[int(s) for s in seeds])
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the command exited with {self.proc.wait()} before answering")
        reply = json.loads(line)
        if reply.get("batch") != self.batch:
            raise RuntimeError(f"the command answered batch {reply.get('batch')} to batch {self.batch}")
        return reply["outcomes"]

    def kill(self):
        self.proc.kill()
        self.proc.wait()


class CommandFunction:
    """``fn(thetas)`` that sends θ to a long-lived process of ``command`` (a list: program and
    arguments) speaking manifam's JSON Lines protocol, one process per Dask worker process.
    The protocol's ``seeds`` and ``key``, when given, go with the request. Calls on one worker take
    turns on its process. A process that exits, or answers garbage, is
    killed and the call raises (Dask then reports the task failed); the next call starts a new one.
    """

    def __init__(self, command):
        self.command = list(command)

    def _process(self):
        key = tuple(self.command)
        with _lock:
            p = _processes.get(key)
            if p is None or p.proc.poll() is not None:
                p = _processes[key] = _Process(self.command)
            return key, p

    def __call__(self, thetas, seeds=None, key=None):
        name, p = self._process()
        with p.lock:
            try:
                return p.request([[float(v) for v in row] for row in thetas], seeds, key)
            except Exception:
                p.kill()
                with _lock:
                    if _processes.get(name) is p:
                        del _processes[name]
                raise

    def __repr__(self):
        return f"CommandFunction({self.command!r})"
