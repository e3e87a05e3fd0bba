"""Model predictive trajectory optimization and tracking (Liu, Paden, Ozguner), in Python.

A thin layer over the Rust crates: ``Controller`` (the streaming feedback-feedforward
controller), ``optimize`` (one trajectory optimization), ``run`` (a closed loop like
``mptrack run``), ``load_scenario`` (what ``run`` starts from) and ``Plant`` (the nonlinear
test vehicle). Arrays in may be lists or of any real dtype; arrays out are float64. Bad
input raises ``ValueError`` naming the argument or the TOML field; a solver failure is a
status, not an exception: ``StepOutput.status`` is a ``StepStatus``, a ``str``-valued enum
that compares equal to its string. A file that cannot be read raises ``OSError``
(``FileNotFoundError`` when it is missing). SI units and radians throughout.
"""

from ._mptrack import (
    LOG_COLUMNS,
    Controller,
    Plant,
    Solution,
    StepOutput,
    __version__,
    load_scenario,
    optimize,
    run,
    state_names,
)
from ._status import StepStatus

__all__ = [
    "LOG_COLUMNS",
    "Controller",
    "Plant",
    "Solution",
    "StepOutput",
    "StepStatus",
    "__version__",
    "load_scenario",
    "optimize",
    "run",
    "state_names",
]
