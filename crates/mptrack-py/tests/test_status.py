"""``mptrack.StepStatus`` against the Rust ``StepStatus``, and file failures as ``OSError``."""

import pathlib
from enum import Enum
from typing import Callable, Dict, List

import pytest

import mptrack
from mptrack import _mptrack


def test_step_status_is_every_rust_variant_in_order() -> None:
    # STEP_STATUSES is the Rust `StepStatus::NAMES`, which a Rust test checks against every
    # variant of the enum: the Python list cannot drift from it unnoticed.
    assert [s.value for s in mptrack.StepStatus] == _mptrack.STEP_STATUSES
    assert len(_mptrack.STEP_STATUSES) == 11
    assert {"deadline_missed", "injected_failure"} <= set(_mptrack.STEP_STATUSES)


def test_step_status_is_a_str() -> None:
    s = mptrack.StepStatus.SOLVED
    assert isinstance(s, str) and isinstance(s, Enum)
    assert s == "solved" and "solved" == s
    assert str(s) == "solved" and f"{s}" == "solved" and f"{s:>8}" == "  solved"
    assert mptrack.StepStatus("kept_nominal") is mptrack.StepStatus.KEPT_NOMINAL
    by_status: Dict[str, int] = {s: 1}
    assert by_status["solved"] == 1  # hashes as its string


def test_step_output_status_is_a_member() -> None:
    ctl = mptrack.Controller()
    ctl.set_reference([[t, 20.0 * t, 0.0, 0.0, 20.0] for t in (0.0, 10.0)])
    out = ctl.step(0.0, [0, 0, 0, 0, 20, 0])
    assert out.status == "solved"
    assert out.status is mptrack.StepStatus.SOLVED
    back = ctl.step(-1.0, [0, 0, 0, 0, 20, 0])
    assert back.status is mptrack.StepStatus.TIME_WENT_BACKWARDS


def test_docs_list_every_status() -> None:
    docs = (pathlib.Path(__file__).resolve().parents[3] / "docs" / "python.md").read_text()
    stub = (
        pathlib.Path(mptrack.__file__).parent / "_mptrack.pyi"
    ).read_text()
    for name in _mptrack.STEP_STATUSES:
        assert f"`{name}`" in docs, name
        assert f'``"{name}"``' in stub, name


def test_a_missing_file_is_file_not_found(tmp_path: pathlib.Path) -> None:
    missing = tmp_path / "no_such_file.toml"
    calls: List[Callable[[], object]] = [
        lambda: mptrack.Controller(str(missing)),
        lambda: mptrack.Controller(missing),
        lambda: mptrack.Plant(missing),
        lambda: mptrack.run(missing),
        lambda: mptrack.load_scenario(missing),
        lambda: mptrack.optimize([[0, 0, 0, 0, 1], [9, 9, 0, 0, 1]], [0] * 6, config=missing),
    ]
    for call in calls:
        with pytest.raises(FileNotFoundError) as e:
            call()
        assert e.value.filename == str(missing)
        assert "cannot read" in str(e.value)


def test_a_missing_reference_csv_is_file_not_found(tmp_path: pathlib.Path) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text('[reference]\ncsv = "missing.csv"\n')
    calls: List[Callable[[], object]] = [
        lambda: mptrack.run(scenario),
        lambda: mptrack.load_scenario(scenario),
    ]
    for call in calls:
        with pytest.raises(FileNotFoundError, match="reference.csv"):
            call()


def test_a_folder_is_an_os_error(tmp_path: pathlib.Path) -> None:
    with pytest.raises(OSError):
        mptrack.run(tmp_path)
    with pytest.raises(OSError):
        mptrack.Controller(tmp_path)


def test_file_errors_are_not_value_errors(tmp_path: pathlib.Path) -> None:
    # A file that cannot be read is no bad value: code catching ValueError for bad settings
    # does not swallow it.
    with pytest.raises(OSError) as e:
        mptrack.run(tmp_path / "missing.toml")
    assert not isinstance(e.value, ValueError)
