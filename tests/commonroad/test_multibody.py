"""mptrack's controller against CommonRoad's multi-body BMW 320i (scripts/multibody.py),
short runs of its table (docs/robustness.md, "The multi-body BMW 320i").

Run by scripts/test.sh in $TARGET/crenv (scripts/commonroad-requirements.txt: the pinned
commonroad-vehicle-models), with the mptrack wheel installed there without dependencies.
The runs are deterministic (the script's sensor noise has a fixed seed); each bound sits between the full
scheme's measured figure and pure pursuit's at the same point, so a controller that falls
back to the baseline's level fails.
"""

import importlib.util
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("multibody", ROOT / "scripts" / "multibody.py")
assert _spec is not None and _spec.loader is not None
mb = importlib.util.module_from_spec(_spec)
sys.modules["multibody"] = mb  # the dataclasses look their module up
_spec.loader.exec_module(mb)

CASES = {c.name: c for c in mb.CASES}

# The evasive lane change's 3.5 m step happens at t = 3-7 s; 8 s covers it and the settling.
EVASIVE_SECONDS = 8.0
# The R = 100 m curve is entered at 3 s and driven at 4 m/s^2 from 5.5 s; 9 s covers entry
# and the steady part.
CURVE_SECONDS = 9.0


def both(manoeuvre, case, seconds):
    return (mb.run(manoeuvre, CASES[case], "full", duration=seconds),
            mb.run(manoeuvre, CASES[case], "pure_pursuit", duration=seconds))


@pytest.mark.parametrize("manoeuvre, case, seconds, bound", [
    # Measured over the 8 s: full 0.0056 m, pure pursuit 0.058 m. 0.02 m is 3.6x the full
    # scheme's figure and a third of pure pursuit's.
    ("evasive", "nominal", EVASIVE_SECONDS, 0.02),
    # 50 ms of dead time the controller is not told of, within the range: full
    # 0.059 m, pure pursuit 0.22 m over the 9 s; 0.1 m is 1.7x the one and under half the
    # other.
    ("curve_r100", "untold 50 ms", CURVE_SECONDS, 0.1),
])
def test_the_full_scheme_holds_the_bmw_closer_than_pure_pursuit(manoeuvre, case, seconds, bound):
    full, pp = both(manoeuvre, case, seconds)
    for r in (full, pp):
        assert not r.spun, r
        assert r.t_end == pytest.approx(seconds), r
        # In control: the CG's sideslip stays a few degrees at these lateral accelerations
        # (measured: at most 0.4 deg).
        assert r.max_sideslip < math.radians(3.0), r
    assert full.resets == 0, full
    assert full.rms_lat < bound, full
    assert full.rms_lat < pp.rms_lat, (full, pp)


def test_the_bmw_s_lateral_limit_lies_just_above_the_iso_lane_change():
    """The cause of the ISO 3888-1 spin: the multi-body BMW's steady-state limit at 60 km/h
    is 9.4 m/s^2 (beyond it the yaw diverges), below mu g = 10.3 m/s^2 of its tyre
    (p_dy1 = 1.0489: roll and load transfer take the rest), and the reference's
    transitions ask for up to 8.6 m/s^2, 92 % of it."""
    a_y, delta = mb.lateral_limit(60 / 3.6)
    assert 8.6 < a_y < 1.0489 * 9.81, a_y
    # Near a neutral car's steering for it, v^2 delta / L (L = 2.579 m): not a numerical spin.
    assert 0.08 < delta < 0.11, delta
