"""The controller's step statuses as a ``str``-valued enum.

The members are written out so that type checkers see them; their values are the Rust
``StepStatus::NAMES`` (``mptrack._mptrack.STEP_STATUSES``), in order, and
``tests/test_status.py`` checks that the two lists are equal. A member is a ``str``: it
compares equal to its value (``out.status == "solved"``), and ``str()`` and f-strings give
the value, as the plain strings did.
"""

from enum import Enum


class StepStatus(str, Enum):
    """What a control step did (``StepOutput.status``), with the Rust ``StepStatus``'s names."""

    #: No optimizer instant fell in this step: the current nominal is tracked.
    TRACKING = "tracking"
    #: The trajectory optimization ran and solved; a new nominal is in force.
    SOLVED = "solved"
    #: The QP did not solve (``solve_status`` says how); the previous nominal stays in force.
    KEPT_NOMINAL = "kept_nominal"
    #: The QP did not solve and the previous nominal had run out: the raw reference is tracked.
    REFERENCE_FALLBACK = "reference_fallback"
    #: The reference ends ``short_by`` seconds before the horizon: no QP was built.
    REFERENCE_TOO_SHORT = "reference_too_short"
    #: The optimizer rejected its input for another reason (``Controller.last_error``).
    OPTIMIZER_ERROR = "optimizer_error"
    #: The QP solved later than ``controller.solve_deadline_us``: the solution is not used.
    DEADLINE_MISSED = "deadline_missed"
    #: A solver failure injected for testing (the Rust simulator's ``[faults]``; a
    #: ``Controller`` never reports it).
    INJECTED_FAILURE = "injected_failure"
    #: The feedback-only scheme loaded the raw reference as its nominal.
    REFERENCE_LOADED = "reference_loaded"
    #: The measurement (or the given estimate) was not finite: the previous command is held.
    MEASUREMENT_REJECTED = "measurement_rejected"
    #: ``t`` was earlier than the previous step's: the previous command is held.
    TIME_WENT_BACKWARDS = "time_went_backwards"

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, format_spec: str) -> str:
        return format(str(self.value), format_spec)
