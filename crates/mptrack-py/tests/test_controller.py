"""`Controller` and `Plant` in a Python loop against `mptrack run`; the streaming contract."""

import json
import math
import pathlib
import threading
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Set, Tuple, Union

import numpy as np
import numpy.typing as npt
import pytest

import mptrack
from conftest import SCENARIOS, Cli, read_csv

F64 = npt.NDArray[np.float64]
#: `(t, plant state, estimate, nominal, feedforward, feedback, command)` of one step.
Row = Tuple[float, F64, F64, F64, F64, F64, F64]

EVASIVE = SCENARIOS / "evasive_lane_change.toml"
# The Python loop calls the same Rust steps on the same doubles as `sim::run`; 1e-9 is the
# issue's bound (observed: equal to the last bit).
LOOP_TOL = 1e-9
STATE = ["s", "y", "theta", "delta", "v", "alpha"]
# metrics.json fields that are wall-clock timings, different in every run.
TIMING = {("realtime_factor",), ("qp", "solve_time_us"), ("lqr", "time_us")}


def noise_off(tmp_path: pathlib.Path) -> pathlib.Path:
    """The evasive lane change with the measurement noise off."""
    text = EVASIVE.read_text()
    assert "[plant" not in text
    p = tmp_path / "evasive_no_noise.toml"
    p.write_text(text + "\n[plant.noise]\ndelta_std = 0.0\nalpha_std = 0.0\n")
    return p


def python_loop(scenario: pathlib.Path, steps: Optional[int] = None) -> List[Row]:
    """`sim::run` rebuilt: measure -> Controller.step -> Plant.step(u, dt), at t0 + k dt."""
    sc = mptrack.load_scenario(scenario)
    ctl = mptrack.Controller(scenario, previous_inputs=sc["previous_inputs"])
    ctl.set_reference(sc["reference"])
    plant = mptrack.Plant(scenario, initial_state=sc["initial_state"], seed=sc["seed"])
    dt, t0 = ctl.dt, sc["t0"]
    assert dt == sc["dt"]
    n = math.floor(sc["duration"] / dt + 1e-9) if steps is None else steps
    rows: List[Row] = []
    for k in range(n):
        t = t0 + k * dt
        x = plant.state
        out = ctl.step(t, plant.measure())
        rows.append((t, x, out.estimate, out.nominal, out.feedforward, out.feedback, out.command))
        plant.step(out.command, dt)
    return rows


def columns(log: Mapping[str, F64]) -> Dict[str, F64]:
    def st(pre: str) -> F64:
        return np.column_stack([log[pre + n] for n in STATE])

    def u(suf: str) -> F64:
        return np.column_stack([log["delta_" + suf], log["alpha_" + suf]])

    return {
        "t": log["t"],
        "plant": st(""),
        "est": st("est_"),
        "nom": st("nom_"),
        "ff": u("ff"),
        "fb": u("fb"),
        "cmd": u("cmd"),
    }


def assert_loop_equals(rows: List[Row], log: Mapping[str, F64]) -> None:
    c = columns(log)
    assert len(rows) == len(c["t"])
    for j, key in enumerate(["t", "plant", "est", "nom", "ff", "fb", "cmd"]):
        got = np.array([r[j] for r in rows])
        np.testing.assert_allclose(got, c[key], rtol=0, atol=LOOP_TOL, err_msg=key)


@pytest.mark.parametrize("noise", ["off", "on"])
def test_python_loop_equals_mptrack_run(cli: Cli, tmp_path: pathlib.Path, noise: str) -> None:
    scenario = noise_off(tmp_path) if noise == "off" else EVASIVE
    out = tmp_path / "run"
    cli("run", scenario, "--out", out)
    assert_loop_equals(python_loop(scenario), read_csv(out / "log.csv"))


@pytest.mark.parametrize("scheme", ["pure_pursuit", "stanley", "lateral_mpc"])
def test_a_baseline_in_a_python_loop_equals_mptrack_run(tmp_path: pathlib.Path, scheme: str) -> None:
    """`Controller` runs the baselines as `mptrack run` does, `[baseline]` read (a look-ahead
    gain off its default changes the log, so the section is not ignored)."""
    text = EVASIVE.read_text()
    assert "[controller]" not in text and "[baseline" not in text
    scenario = tmp_path / f"evasive_{scheme}.toml"
    scenario.write_text(text + f'\n[controller]\nscheme = "{scheme}"\n'
                        "\n[baseline.pure_pursuit]\nlookahead_gain = 0.9\n")
    log, _ = mptrack.run(scenario)
    assert_loop_equals(python_loop(scenario), log)
    if scheme == "pure_pursuit":
        default = tmp_path / "evasive_pp_default.toml"
        default.write_text(text + '\n[controller]\nscheme = "pure_pursuit"\n')
        log_default, _ = mptrack.run(default)
        assert not np.array_equal(log_default["delta_cmd"], log["delta_cmd"])


def test_a_baseline_takes_one_reference_and_no_estimate() -> None:
    ctl = mptrack.Controller({"controller": {"scheme": "pure_pursuit"}})
    ctl.set_reference(straight())
    out = ctl.step(0.0, [0, 0.2, 0, 0, 20, 0])
    assert out.status == "tracking" and out.command[0] < 0  # steers back to y = 0
    assert ctl.failures == 0 and ctl.last_error is None
    with pytest.raises(ValueError, match="baseline"):
        ctl.set_reference(straight())
    with pytest.raises(ValueError, match="x_est"):
        ctl.step_with_estimate(0.02, [0, 0, 0, 0, 20, 0])


def strip_timing(d: Mapping[str, Any], path: Tuple[str, ...] = ()) -> Dict[str, Any]:
    return {
        k: strip_timing(v, path + (k,)) if isinstance(v, dict) else v
        for k, v in d.items()
        if path + (k,) not in TIMING
    }


def test_run_equals_the_cli_files(cli: Cli, tmp_path: pathlib.Path) -> None:
    out = tmp_path / "run"
    cli("run", EVASIVE, "--out", out)
    log, metrics = mptrack.run(EVASIVE)
    ref = read_csv(out / "log.csv")
    assert list(log) == list(ref) == mptrack.LOG_COLUMNS
    for name, col in ref.items():
        assert log[name].dtype == np.float64 and log[name].ndim == 1
        np.testing.assert_array_equal(log[name], col, err_msg=name)
    with open(out / "metrics.json") as f:
        expected = json.load(f)
    assert strip_timing(metrics) == strip_timing(expected)
    assert metrics["safety"]["overlap"] is False


def test_run_default_is_the_builtin_evasive_lane_change() -> None:
    log_a, m_a = mptrack.run()
    log_b, m_b = mptrack.run(EVASIVE)
    np.testing.assert_array_equal(log_a["y"], log_b["y"])
    assert strip_timing(m_a) == strip_timing(m_b)
    # The seed changes the noise, the solver override is taken.
    log_c, _ = mptrack.run(seed=2)
    assert not np.array_equal(log_a["est_alpha"], log_c["est_alpha"])
    # `None` keeps the scenario's seed and solver (the stub types them Optional for it).
    log_d, _ = mptrack.run(EVASIVE, seed=None, solver=None)
    np.testing.assert_array_equal(log_d["y"], log_b["y"])


def straight(v: float = 20.0, y: float = 0.0, t_end: float = 12.0, dt: float = 0.1) -> F64:
    t = np.arange(0.0, t_end + dt / 2, dt)
    return np.column_stack([t, v * t, np.full_like(t, y), 0 * t, np.full_like(t, v)])


def test_set_reference_mid_run_is_a_replan() -> None:
    """A new reference 3.5 m to the left, given between two optimizer instants: nothing
    changes until the next instant, which solves on it; the car then moves over."""
    def loop(switch_at: Optional[int] = None) -> List[Tuple[float, mptrack.StepStatus, F64, F64]]:
        ctl = mptrack.Controller()
        ctl.set_reference(straight())
        plant = mptrack.Plant(
            {"plant": {"noise": {"delta_std": 0, "alpha_std": 0}}},
            initial_state=[0, 0, 0, 0, 20, 0],
        )
        outs: List[Tuple[float, mptrack.StepStatus, F64, F64]] = []
        for k in range(300):  # 6 s
            t = k * ctl.dt
            if switch_at is not None and k == switch_at:
                ctl.set_reference(straight(y=3.5))
            out = ctl.step(t, plant.measure())
            outs.append((t, out.status, out.command, plant.state))
            plant.step(out.command, ctl.dt)
        return outs

    base, moved = loop(), loop(switch_at=51)  # t = 1.02 s; next instant t = 1.1 s (k = 55)
    for k in range(55):
        assert np.array_equal(base[k][2], moved[k][2]), k
    assert moved[55][1] == "solved"
    assert not np.array_equal(base[55][2], moved[55][2])
    assert moved[55][2][0] > base[55][2][0]  # steering to the left
    # Settled in the new lane: the lateral tracking of the closed loop on a straight road
    # is at the centimetre level (docs); 0.1 m leaves a margin for the 3.5 m step.
    SETTLED_TOL = 0.1
    assert abs(moved[-1][3][1] - 3.5) < SETTLED_TOL
    assert abs(base[-1][3][1]) < SETTLED_TOL


def test_list_float32_and_integer_input() -> None:
    ref = straight()
    x = np.array([0.0, 0.0, 0.0, 0.0, 20.0, 0.0])
    outs: List[F64] = []
    cases: List[Tuple[Any, Any]] = [
        (ref, x),
        (ref.tolist(), x.tolist()),
        (ref, x.astype(np.float32)),  # exact in float32
        (ref, x.astype(np.int64)),
        (ref.astype(np.float32), x.astype(np.float32)),  # ref rounded: close, not equal
    ]
    for r, xs in cases:
        ctl = mptrack.Controller()
        ctl.set_reference(r)
        out = ctl.step(0.0, xs)
        assert out.status == "solved"
        for a in (out.command, out.feedforward, out.feedback, out.nominal, out.estimate):
            assert a.dtype == np.float64
        outs.append(out.command)
    for c in outs[1:4]:
        assert np.array_equal(c, outs[0])
    assert np.all(np.isfinite(outs[4]))


@pytest.mark.parametrize(
    "config, needle",
    [
        ({"optimizer": {"horizn": 5}}, "optimizer.horizn"),
        ({"optimizer": {"beta": 1.5}}, "optimizer.beta"),
        ({"optimizer": {"dt": 0}}, "optimizer.dt"),  # the former hang
        ({"feedback": {"dt": 0.03}}, "feedback.dt"),
        ({"controller": {"headroom": [0.2, 0]}}, "controller.headroom[0]"),
        ({"controller": {"scheme": "stanly"}}, "controller"),
        ({"baseline": {"pure_pursuit": {"lookahead_gain": -1}}}, "baseline.pure_pursuit"),
        ({"baseline": {"stanly": {}}}, "baseline.stanly"),
        ({"filter": {"kind": "magic"}}, "filter"),
        ({"vehicle": {"wheelbase": "long"}}, "vehicle"),
        ({"optimzer": {}}, "optimzer"),
        (42, "config"),
    ],
)
def test_bad_config_names_the_field(config: Any, needle: str) -> None:
    with pytest.raises(ValueError) as e:
        mptrack.Controller(config)
    assert needle in str(e.value), str(e.value)


def test_bad_step_input_names_the_argument() -> None:
    ctl = mptrack.Controller()
    with pytest.raises(ValueError, match="set_reference"):
        ctl.step(0.0, [0, 0, 0, 0, 20, 0])
    bad_refs: List[Tuple[Any, str]] = [
        (np.zeros((4, 5)), "ref"),
        ([[0, 0, 0, 0, 20], [0, 1, 0, 0, 20]], "ref"),  # t does not increase
        ([[0, 0, 0, 0, 20]], "ref"),
        (np.zeros((3, 6)), "ref"),
        ([["a"] * 5] * 3, "ref"),
        (np.ones((3, 5), dtype=complex), "ref"),
    ]
    for bad, needle in bad_refs:
        with pytest.raises(ValueError) as e:
            ctl.set_reference(bad)
        assert needle in str(e.value)
    ctl.set_reference(straight())
    bad_states: List[Any] = [[0, 0, 0], "abc", [[0] * 6], None]
    for bad_x in bad_states:
        with pytest.raises(ValueError) as e:
            ctl.step(0.0, bad_x)
        assert "x" in str(e.value)
    plant = mptrack.Plant()
    with pytest.raises(ValueError, match="dt"):
        plant.step([0, 0], -0.1)
    with pytest.raises(ValueError, match="command"):
        plant.step([0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="plant.initial.v"):
        mptrack.Plant(initial_state=[0, 0, 0, 0, -1, 0])
    with pytest.raises(ValueError, match="plant.mass"):
        mptrack.Plant({"plant": {"mass": -5}})
    with pytest.raises(FileNotFoundError, match="scenario"):
        mptrack.run("/no/such/scenario.toml")
    with pytest.raises(FileNotFoundError, match="config"):
        mptrack.Controller("/no/such/file.toml")
    with pytest.raises(ValueError, match="solver"):
        mptrack.run(solver="osqp")
    # A value of the wrong type: a TypeError naming the argument.
    # (The wrong type is the point: it is typed `Any` to get past the type checker.)
    abc: Any = "abc"
    wrong_types: List[Tuple[Callable[[], object], str]] = [
        (lambda: mptrack.run(seed=abc), "seed"),
        (lambda: mptrack.load_scenario(seed=abc), "seed"),
        (lambda: mptrack.Plant(seed=abc), "seed"),
        (lambda: ctl.step(abc, [0, 0, 0, 0, 20, 0]), "t"),
        (lambda: plant.step([0, 0], abc), "dt"),
    ]
    for call, name in wrong_types:
        with pytest.raises(TypeError, match=f"'{name}'"):
            call()


def test_no_step_returns_a_non_finite_command() -> None:
    """Rejected measurements, time going backwards, a short reference, a car far off."""
    ctl = mptrack.Controller()
    ctl.set_reference(straight(t_end=6.0))
    plant = mptrack.Plant(initial_state=[0, 0, 0, 0, 20, 0])
    statuses: Set[str] = set()
    t = 0.0
    for k in range(200):
        t = k * ctl.dt
        y = plant.measure()
        if k == 20:
            y[1] = np.nan
        if k == 21:
            y[4] = np.inf
        if k == 40:
            y[1] += 50.0  # a jump far from the nominal
        out = ctl.step(t, y)
        statuses.add(out.status)
        assert np.all(np.isfinite(out.command)), (k, out.status)
        assert np.all(np.isfinite(out.feedforward))
        plant.step(out.command, ctl.dt)
    back = ctl.step(t - 1.0, plant.measure())
    assert back.status == "time_went_backwards" and np.all(np.isfinite(back.command))
    # A time that is not a number is no time going backwards: a ValueError naming `t`, and
    # the controller goes on as if the call had not been made.
    for bad_t in (float("nan"), float("inf"), float("-inf")):
        with pytest.raises(ValueError, match=r"^t: must be finite, got (NaN|inf|-inf)"):
            ctl.step(bad_t, plant.measure())
        with pytest.raises(ValueError, match=r"^t: must be finite"):
            ctl.step_with_estimate(bad_t, plant.measure())
    after = ctl.step(t + ctl.dt, plant.measure())
    assert after.status != "time_went_backwards" and np.all(np.isfinite(after.command))
    # The 6 s reference does not cover a 5 s horizon from t = 1.1 s on.
    assert {"measurement_rejected", "reference_too_short"} <= statuses, statuses
    assert "reference" in (ctl.last_error or "")


def test_reference_too_short_says_by_how_much() -> None:
    ctl = mptrack.Controller()
    ctl.set_reference(straight(t_end=3.0))
    out = ctl.step(0.0, [0, 0, 0, 0, 20, 0])
    assert out.status == "reference_too_short"
    # The horizon [0, 5] s against a reference ending at 3 s.
    assert out.short_by == pytest.approx(2.0, abs=1e-12)
    assert out.detail is not None and "2.000 s" in out.detail


def test_gil_is_released_while_running() -> None:
    """Another Python thread runs during the middle of `run` and `optimize`."""
    def probe(call: Callable[[], object]) -> int:
        times: List[float] = []
        span: Dict[str, float] = {}

        def worker() -> None:
            span["start"] = time.perf_counter()
            call()
            span["end"] = time.perf_counter()

        th = threading.Thread(target=worker)
        th.start()
        while th.is_alive():
            times.append(time.perf_counter())
        th.join()
        a, b = span["start"], span["end"]
        mid = [x for x in times if a + 0.25 * (b - a) < x < b - 0.25 * (b - a)]
        return len(mid)

    assert probe(lambda: mptrack.run()) > 0
    ref = mptrack.load_scenario(SCENARIOS / "paper_trajectory_optimization.toml")["reference"]
    # The largest horizon (optimizer::MAX_HORIZON) on the dense backend: O(N^3), ~1 ms.
    big = {"optimizer": {"frame": "world", "horizon": 200, "dt": 0.025}}
    assert probe(lambda: mptrack.optimize(ref, [0, 0, 0, 0, 20, 0], config=big, solver="own")) > 0


def test_plant_steps_and_measures() -> None:
    p = mptrack.Plant({"plant": {"noise": {"delta_std": 0, "alpha_std": 0}}},
                      initial_state=[0, 0, 0, 0, 10, 0])
    assert np.array_equal(p.measure(), p.state)
    x = p.step([0.0, 0.0], 1.0)
    assert p.time == pytest.approx(1.0)
    assert x.dtype == np.float64 and x.shape == (6,)
    # Coasting at 10 m/s against drag and rolling resistance: slower, still ahead.
    assert 9.0 < x[4] < 10.0 and 9.0 < x[0] < 10.0


def test_solve_time_is_given_exactly_in_the_steps_that_solve() -> None:
    """`StepOutput.solve_us`: a positive finite time [us] in every step with a QP (one per
    optimizer interval of 0.1 s, i.e. every 5th feedback step), `None` in the others."""
    sc = mptrack.load_scenario(EVASIVE)
    ctl = mptrack.Controller(EVASIVE, previous_inputs=sc["previous_inputs"])
    ctl.set_reference(sc["reference"])
    plant = mptrack.Plant(EVASIVE, initial_state=sc["initial_state"], seed=sc["seed"])
    timed = 0
    for k in range(50):
        out = ctl.step(sc["t0"] + k * ctl.dt, plant.measure())
        assert (out.solve_us is None) == (out.solve_status is None), k
        if out.solve_us is not None:
            assert math.isfinite(out.solve_us) and out.solve_us > 0.0, (k, out.solve_us)
            timed += 1
        plant.step(out.command, ctl.dt)
    assert timed == 10
