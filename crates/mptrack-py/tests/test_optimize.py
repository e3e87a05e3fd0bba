"""`mptrack.optimize` against `mptrack optimize` (the paper's test, Sec. IV.A)."""

import json
import pathlib
from typing import Any, Dict

import numpy as np
import numpy.typing as npt
import pytest

import mptrack
from conftest import SCENARIOS, Cli, read_csv

F64 = npt.NDArray[np.float64]

PAPER = SCENARIOS / "paper_trajectory_optimization.toml"
# Both sides run the same Rust code on the same doubles; the CSV holds shortest round-trip
# decimals. What remains is the bound, far above the last-bit level.
CSV_TOL = 1e-12
STATE = ["s", "y", "theta", "delta", "v", "alpha"]
X0 = [0.0, 0.0, 0.0, 0.0, 20.0, 0.0]


@pytest.fixture(scope="module")
def paper_cli(cli: Cli, tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Any]:
    out = tmp_path_factory.mktemp("optimize")
    cli("optimize", PAPER, "--out", out)
    return {
        "reference": read_csv(out / "reference.csv"),
        "nominal": read_csv(out / "nominal.csv"),
        "feedforward": read_csv(out / "feedforward.csv"),
        "summary": json.loads((out / "summary.json").read_text()),
    }


def paper_reference() -> F64:
    """The paper's segment reference, as `run` and `optimize` build it from the file."""
    ref: F64 = mptrack.load_scenario(PAPER)["reference"]
    return ref


def states(cols: Dict[str, F64]) -> F64:
    return np.column_stack([cols[n] for n in STATE])


def test_paper_test_equals_the_cli_csvs(paper_cli: Dict[str, Any]) -> None:
    sol = mptrack.optimize(paper_reference(), X0, config=PAPER, previous_inputs=[[0, 0]])
    assert sol.status == "solved" == paper_cli["summary"]["status"]
    assert sol.iterations == paper_cli["summary"]["iterations"]
    np.testing.assert_allclose(sol.times, paper_cli["nominal"]["t"], rtol=0, atol=CSV_TOL)
    np.testing.assert_allclose(sol.nominal, states(paper_cli["nominal"]), rtol=0, atol=CSV_TOL)
    np.testing.assert_allclose(
        sol.reference, states(paper_cli["reference"]), rtol=0, atol=CSV_TOL
    )
    ff = np.column_stack([paper_cli["feedforward"]["delta_in"], paper_cli["feedforward"]["alpha_in"]])
    np.testing.assert_allclose(sol.feedforward, ff, rtol=0, atol=CSV_TOL)
    assert abs(sol.objective - paper_cli["summary"]["objective"]) <= CSV_TOL * max(
        1.0, abs(sol.objective)
    )
    assert sol.feedforward.shape == (50, 2) and sol.nominal.shape == (51, 6)
    for a in (sol.feedforward, sol.nominal, sol.reference, sol.times):
        assert a.dtype == np.float64


def test_reference_window_as_input_gives_the_same_solution(paper_cli: Dict[str, Any]) -> None:
    """The CLI's own reference.csv (t + the state, 7 columns) as the reference."""
    ref = np.column_stack([paper_cli["reference"]["t"], states(paper_cli["reference"])])
    sol = mptrack.optimize(ref, X0, config=PAPER)
    np.testing.assert_allclose(sol.nominal, states(paper_cli["nominal"]), rtol=0, atol=CSV_TOL)
    # `t0=None` is the reference's first time (0 here), `solver=None` the config's.
    same = mptrack.optimize(ref, X0, config=PAPER, t0=None, solver=None)
    np.testing.assert_array_equal(same.times, sol.times)


def test_path_frame_equals_the_cli(cli: Cli, tmp_path: pathlib.Path) -> None:
    text = PAPER.read_text().replace('frame = "world"', 'frame = "path"')
    assert 'frame = "path"' in text
    sc = tmp_path / "paper_path.toml"
    sc.write_text(text)
    cli("optimize", sc, "--out", tmp_path / "o")
    nom = read_csv(tmp_path / "o" / "nominal.csv")
    sol = mptrack.optimize(paper_reference(), X0, config=sc)
    assert sol.status == "solved"
    np.testing.assert_allclose(sol.nominal, states(nom), rtol=0, atol=CSV_TOL)


def test_list_and_integer_input_equal_float64() -> None:
    ref = paper_reference()
    a = mptrack.optimize(ref, np.array(X0), config=PAPER)
    b = mptrack.optimize(ref.tolist(), [0, 0, 0, 0, 20, 0], config=PAPER)
    c = mptrack.optimize(ref, np.array(X0, dtype=np.int32), config=PAPER)
    for s in (b, c):
        assert np.array_equal(s.nominal, a.nominal)
        assert np.array_equal(s.feedforward, a.feedforward)


def test_float32_input() -> None:
    ref = paper_reference()
    a = mptrack.optimize(ref, X0, config=PAPER)
    # x0 is exact in float32; the reference is rounded to float32 (relative 2^-24).
    b = mptrack.optimize(ref.astype(np.float32), np.array(X0, dtype=np.float32), config=PAPER)
    assert b.status == "solved" and b.nominal.dtype == np.float64
    rounding = np.abs(ref.astype(np.float32).astype(np.float64) - ref).max()
    # The solution of this strictly convex QP moves with its data at a rate of order one
    # (Q tracks the reference with unit gain); 100 is a generous bound on that rate.
    LIPSCHITZ_BOUND = 100.0
    assert np.abs(b.nominal - a.nominal).max() <= LIPSCHITZ_BOUND * rounding


def test_solver_failure_is_a_status() -> None:
    """v <= 5 m/s one step after 20 m/s cannot be met with alpha_in >= -4 m/s^2."""
    cfg = {
        "optimizer": {
            "frame": "world",
            "state_constraints": [{"g": [0, 0, 0, 0, 1, 0], "h": 5.0}],
        }
    }
    sol = mptrack.optimize(paper_reference(), X0, config=cfg)
    assert sol.status != "solved"
    assert sol.status in ("infeasible", "max_iterations", "numerical_error")


def test_clarabel_backend_agrees() -> None:
    ref = paper_reference()
    own = mptrack.optimize(ref, X0, config=PAPER, solver="own")
    try:
        cl = mptrack.optimize(ref, X0, config=PAPER, solver="clarabel")
    except ValueError as e:  # a wheel built without the `clarabel` feature
        pytest.skip(str(e))
    assert cl.solver == "clarabel" and cl.status == "solved"
    # The backends' agreement on the QP variables, |u_own - u_cl|_inf / (1 + |u_cl|_inf):
    # AGREE_TOL of crates/mptrack/tests/properties.rs (Clarabel's 1e-10 gap tolerance, with
    # weakly active sides missed by ~1e-6).
    AGREE_TOL = 1e-6
    u_own, u_cl = own.feedforward, cl.feedforward
    assert np.abs(u_own - u_cl).max() / (1 + np.abs(u_cl).max()) <= AGREE_TOL


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"x0": [0, 0, 0]}, "x0"),
        ({"x0": [0, 0, 0, 0, float("nan"), 0]}, "x0[4]"),
        ({"x0": ["a", "b", "c", "d", "e", "f"]}, "x0"),
        ({"ref": np.zeros((5, 4))}, "ref"),
        ({"ref": [[0, 0, 0, 0, 20], [0, 1, 0, 0, 20]]}, "ref"),
        ({"ref": [[0, 0, 0, 0, 20], [1, 20, 0, 0, 20]]}, "ref"),  # too short for N = 50
        ({"solver": "osqp"}, "solver"),
        ({"previous_inputs": [[0, 0, 0]]}, "previous_inputs"),
        ({"config": {"optimizer": {"horizon": 0}}}, "optimizer.horizon"),
        ({"config": {"vehicle": {"wheelbase": -1}}}, "vehicle.wheelbase"),
        ({"config": {"optimizer": {"beta": 2}}}, "optimizer.beta"),
        ({"config": {"optimizer": {"horizn": 5}}}, "optimizer.horizn"),
        ({"config": {"optimiser": {}}}, "optimiser"),
        ({"t0": float("inf")}, "t0"),
    ],
)
def test_bad_input_names_the_argument(kwargs: Dict[str, Any], needle: str) -> None:
    args: Dict[str, Any] = {"ref": paper_reference(), "x0": X0, "config": PAPER}
    args.update(kwargs)
    with pytest.raises(ValueError) as e:
        mptrack.optimize(**args)
    assert needle in str(e.value), str(e.value)
