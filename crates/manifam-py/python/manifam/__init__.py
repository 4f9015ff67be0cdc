"""manifam: discover and model the continuous families of actions with which a robot hand succeeds.

The package runs the whole method of Sun, King and Pollard (2021) with an evaluator written in
Python, and reads the family files it writes::

    import numpy as np
    import manifam

    def evaluate(thetas):                     # thetas: float64 array of shape (n, d)
        return np.linalg.norm(thetas, axis=1) < 0.5

    space = manifam.Space([-1, -1, -1], [1, 1, 1], names=["x", "y", "z"])
    result = manifam.run(space, evaluate, "runs/ball", seed=0, quick=True)
    X, strategy = result.family.sample(10, seed=0)

``manifam.run`` writes the same run directory as the ``manifam run`` command (``model.json``,
``candidates/``, ``summary.json``, ``samples.csv``, ``run.sqlite``, ``run.log``) and continues an
interrupted run when called again with the same ``out``. ``manifam.Run`` is the same run driven
by ask/tell; ``manifam.dask`` evaluates on a Dask cluster. The package also installs the
``manifam`` command.
"""

from ._native import Family, Space, Task, __version__, task, tasks
from ._run import Result, Run, run

__all__ = [
    "Family",
    "Result",
    "Run",
    "Space",
    "Task",
    "__version__",
    "run",
    "task",
    "tasks",
]
