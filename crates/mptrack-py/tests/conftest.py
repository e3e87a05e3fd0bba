"""Shared fixtures: the repository, the `mptrack` binary, and CSV reading."""

import csv
import os
import pathlib
import subprocess
from typing import Callable, Dict, Optional, Union

import numpy as np
import numpy.typing as npt
import pytest

#: Runs `mptrack ARGS...` (the `cli` fixture).
Cli = Callable[..., "subprocess.CompletedProcess[str]"]

ROOT = pathlib.Path(__file__).resolve().parents[3]
SCENARIOS = ROOT / "scenarios"


def _binary() -> Optional[pathlib.Path]:
    env = os.environ.get("MPTRACK_BIN")
    if env:
        return pathlib.Path(env)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    found = [target / prof / "mptrack" for prof in ("release", "debug")]
    found = [p for p in found if p.exists()]
    # The newest build, so that a stale profile does not answer for the current code.
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


@pytest.fixture(scope="session")
def mptrack_bin() -> pathlib.Path:
    """The `mptrack` binary (MPTRACK_BIN, or target/{release,debug}/mptrack)."""
    p = _binary()
    if p is None or not p.exists():
        pytest.fail(
            "the mptrack binary is needed: build it with `cargo build -p mptrack-cli` "
            "or set MPTRACK_BIN (scripts/test.sh does)"
        )
    return p


@pytest.fixture(scope="session")
def cli(mptrack_bin: pathlib.Path) -> Cli:
    """Runs `mptrack ARGS...`; fails the test on a non-zero exit."""

    def call(
        *args: Union[str, "os.PathLike[str]", float],
        cwd: Optional[pathlib.Path] = None,
    ) -> "subprocess.CompletedProcess[str]":
        r = subprocess.run(
            [str(mptrack_bin), *map(str, args)],
            cwd=cwd,
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, f"mptrack {' '.join(map(str, args))}: {r.stderr}"
        return r

    return call


def read_csv(path: Union[str, "os.PathLike[str]"]) -> Dict[str, npt.NDArray[np.float64]]:
    """A CSV with a header row as a dict of float64 columns."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    # float() parses the shortest round-trip text the CLI writes back to the same double.
    header = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64)
    return {name: data[:, j] for j, name in enumerate(header)}
