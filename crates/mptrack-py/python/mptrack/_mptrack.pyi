"""Type stubs of the compiled module ``mptrack._mptrack`` (re-exported by ``mptrack``)."""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._status import StepStatus

_F64 = npt.NDArray[np.float64]
#: A real array: a nested list or tuple of numbers, or an ndarray of a bool, integer or
#: floating dtype.
_Real = Union[npt.ArrayLike, Sequence[float]]
#: ``None`` (the paper's defaults), a dict of TOML sections, or the path of a TOML file.
_Config = Union[None, Mapping[str, Any], str, "os.PathLike[str]"]

__version__: str
#: The columns of ``log.csv``, in order (the keys of ``run``'s log).
LOG_COLUMNS: List[str]
#: The Rust ``StepStatus::NAMES``: the values of ``StepStatus``, in order.
STEP_STATUSES: List[str]

def state_names() -> List[str]:
    """The state components ``["s", "y", "theta", "delta", "v", "alpha"]``."""

class StepOutput:
    """What the controller did in one step."""

    @property
    def status(self) -> StepStatus:
        """What happened (a ``str``): ``"tracking"``, ``"solved"``, ``"kept_nominal"``,
        ``"reference_fallback"``, ``"reference_too_short"``, ``"optimizer_error"``,
        ``"deadline_missed"``, ``"injected_failure"``, ``"reference_loaded"``,
        ``"measurement_rejected"`` or ``"time_went_backwards"``."""
    @property
    def detail(self) -> Optional[str]:
        """The cause of a status other than tracking or solved, in words."""
    @property
    def short_by(self) -> Optional[float]:
        """How far the reference falls short of the horizon [s] (``"reference_too_short"``)."""
    @property
    def solve_status(self) -> Optional[str]:
        """The QP's status if a solve ran in this step."""
    @property
    def solve_us(self) -> Optional[float]:
        """Build + solve time [us] of the trajectory optimization of this step, else ``None``."""
    @property
    def command(self) -> _F64:
        """``[delta_in, alpha_in]`` [rad, m/s^2], saturated: apply it until the next step."""
    @property
    def feedforward(self) -> _F64:
        """The feedforward part ``[delta_in, alpha_in]``."""
    @property
    def feedback(self) -> _F64:
        """The feedback part ``[delta_in, alpha_in]`` (before saturation)."""
    @property
    def nominal(self) -> _F64:
        """The nominal state ``[s, y, theta, delta, v, alpha]`` at this step (world)."""
    @property
    def estimate(self) -> _F64:
        """The filtered state (or the estimate given to ``step_with_estimate``)."""
    @property
    def saturated(self) -> bool:
        """Whether the command was clipped to the input limits."""
    @property
    def reset(self) -> bool:
        """Whether the optimizer's initial state was reset to the measured state."""

class Controller:
    """The streaming feedback-feedforward controller (Fig. 1 of the paper), or a baseline.

    ``config``: ``None`` (the paper's defaults), a dict of TOML sections
    (``{"optimizer": {"horizon": 30}}``) or the path of a TOML file (a scenario file works:
    ``[vehicle]``, ``[optimizer]``, ``[feedback]``, ``[controller]``, ``[filter]``,
    ``[baseline]`` are read). ``controller.scheme`` chooses the law: ``"full"`` (default),
    ``"feedforward"``, ``"feedback"``, or a baseline, ``"pure_pursuit"``, ``"stanley"``,
    ``"lateral_mpc"``, as ``mptrack run`` runs them. A baseline takes one reference and
    has no ``step_with_estimate`` (``ValueError``).
    ``previous_inputs``: ``u(t-1), u(t-2), ...`` as ``(M, 2)`` rows.
    Raises ``ValueError`` naming the TOML field for a bad setting (the checks across
    sections included), ``OSError`` for a file that cannot be read.
    """

    def __init__(self, config: _Config = None, previous_inputs: Optional[_Real] = None) -> None: ...
    @property
    def dt(self) -> float:
        """The feedback interval ``feedback.dt`` [s]."""
    @property
    def optimizer_dt(self) -> float:
        """The optimizer interval ``optimizer.dt`` [s]."""
    @property
    def last_error(self) -> Optional[str]:
        """The error of the last optimizer call that returned one, as text."""
    @property
    def failures(self) -> int:
        """Optimizer solves that did not return ``"solved"``."""
    def set_reference(self, ref: _Real) -> None:
        """Replace the reference: ``(K, 5)`` columns ``t, s, y, theta, v`` or ``(K, 7)``
        columns ``t, s, y, theta, delta, v, alpha``. Takes effect at the next optimizer
        instant (the first call at once)."""
    def step(self, t: float, x: _Real) -> StepOutput:
        """One feedback step at ``t`` [s] with the measured ``[s, y, theta, delta, v, alpha]``."""
    def step_with_estimate(self, t: float, x_est: _Real) -> StepOutput:
        """One step with the caller's own state estimate instead of the built-in filter."""

class Solution:
    """One trajectory optimization's result (world coordinates)."""

    @property
    def feedforward(self) -> _F64:
        """``(N, 2)``."""
    @property
    def nominal(self) -> _F64:
        """``(N + 1, 6)``."""
    @property
    def reference(self) -> _F64:
        """The reference window, ``(N + 1, 6)``."""
    @property
    def times(self) -> _F64:
        """``t0 + k dt``, ``(N + 1,)`` [s]."""
    @property
    def status(self) -> str:
        """``"solved"``, ``"max_iterations"``, ``"infeasible"`` or ``"numerical_error"``."""
    @property
    def objective(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def solve_time(self) -> float:
        """Build + solve time [s]."""
    @property
    def solver(self) -> str: ...

def optimize(
    ref: _Real,
    x0: _Real,
    config: _Config = None,
    previous_inputs: Optional[_Real] = None,
    t0: Optional[float] = 0.0,
    solver: Optional[str] = "riccati",
) -> Solution:
    """One trajectory optimization (Sec. III.A) in world coordinates; releases the GIL.

    ``t0=None``: the reference's first time; ``solver=None``: the config's
    ``optimizer.solver``."""

def run(
    scenario: Union[None, str, "os.PathLike[str]"] = None,
    seed: Optional[int] = 1,
    solver: Optional[str] = "riccati",
) -> Tuple[Dict[str, _F64], Dict[str, Any]]:
    """A closed loop like ``mptrack run``: ``(log, metrics)``; releases the GIL.

    ``seed=None``, ``solver=None``: the scenario's. ``OSError`` for a file that cannot be
    read (the scenario, its reference CSV)."""

def load_scenario(
    scenario: Union[None, str, "os.PathLike[str]"] = None,
    seed: Optional[int] = 1,
) -> Dict[str, Any]:
    """What ``run`` starts from: ``reference`` (K, 7), ``initial_state``, ``previous_inputs``,
    ``t0``, ``duration``, ``dt``, ``seed``. ``seed=None``: the scenario's."""

class Plant:
    """The nonlinear test vehicle with its noisy sensor."""

    def __init__(
        self,
        config: _Config = None,
        initial_state: Optional[_Real] = None,
        seed: Optional[int] = None,
    ) -> None: ...
    def step(self, command: _Real, dt: float) -> _F64:
        """Apply ``[delta_in, alpha_in]`` for ``dt`` [s]; returns the new state."""
    @property
    def state(self) -> _F64:
        """The true state ``[s, y, theta, delta, v, alpha]``."""
    @property
    def time(self) -> float:
        """Time since construction [s]."""
    def measure(self) -> _F64:
        """A noisy measurement of the state."""
