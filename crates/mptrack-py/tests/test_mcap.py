"""`mptrack run --mcap`: run.mcap read back with the `mcap` package, each JSON message
validated against the schema embedded in the file and, for the foxglove.* types, against
Foxglove's official JSON schemas.

The official schemas come from the npm package @foxglove/schemas at the version that
scripts/test.sh pins; it unpacks them into one `<schema name>.json` per type and points
FOXGLOVE_SCHEMAS at that folder. Without FOXGLOVE_SCHEMAS that test is skipped.
"""

import json
import os
import pathlib
from collections import Counter
from typing import Any, Dict, Iterator, Tuple, Union

import jsonschema
import pytest
from mcap.reader import make_reader

from conftest import SCENARIOS, Cli, read_csv

# A 3 s run: long enough for every rate of the log to publish several times
# (the static topics every 1 s, the trails every 0.1 s).
DURATION = 3.0

PER_STEP = [
    "/mptrack/scene/vehicles",
    "/mptrack/tf",
    "/mptrack/state",
    "/mptrack/inputs",
    "/mptrack/errors",
    "/mptrack/solver",
]
EXPECTED_SCHEMAS = {
    "/mptrack/scene/road": "foxglove.SceneUpdate",
    "/mptrack/scene/vehicles": "foxglove.SceneUpdate",
    "/mptrack/tf": "foxglove.FrameTransform",
    "/mptrack/path/reference": "foxglove.PosesInFrame",
    "/mptrack/path/nominal": "foxglove.PosesInFrame",
    "/mptrack/path/actual": "foxglove.PosesInFrame",
    "/mptrack/state": "mptrack.State",
    "/mptrack/inputs": "mptrack.Inputs",
    "/mptrack/errors": "mptrack.Errors",
    "/mptrack/solver": "mptrack.SolverStatus",
}


@pytest.fixture(scope="module")
def run_dir(cli: Cli, tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """A short evasive lane change run with --mcap."""
    d = tmp_path_factory.mktemp("mcap")
    text = (SCENARIOS / "evasive_lane_change.toml").read_text()
    assert "duration = 15.0" in text
    scenario = d / "short.toml"
    scenario.write_text(text.replace("duration = 15.0", f"duration = {DURATION}", 1))
    cli("run", scenario, "--mcap", "--out", d / "out")
    return d / "out"


def messages(path: pathlib.Path) -> Iterator[Tuple[Any, Any, Any, Any]]:
    """(schema, channel, message, decoded JSON) of every message, in file order."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            yield schema, channel, message, json.loads(message.data)


def validator(schema_json: Union[str, bytes]) -> Any:
    schema = json.loads(schema_json)
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)


def test_channels_counts_and_times(run_dir: pathlib.Path) -> None:
    rows = len(read_csv(run_dir / "log.csv")["t"])
    with open(run_dir / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == EXPECTED_SCHEMAS
    for c in summary.channels.values():
        assert c.message_encoding == "json"
        assert summary.schemas[c.schema_id].encoding == "jsonschema"
    counts: Counter[str] = Counter()
    last: Dict[str, int] = {}
    for _, channel, message, _ in messages(run_dir / "run.mcap"):
        counts[channel.topic] += 1
        assert message.log_time > last.get(channel.topic, -1), channel.topic
        last[channel.topic] = message.log_time
    for topic in PER_STEP:
        assert counts[topic] == rows, topic
    with open(run_dir / "run.mcap", "rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "mptrack.run"]
    dt = float(meta.metadata["feedback_dt_s"])
    # Periods of 0.1 s (trails) and 1 s (static content), in feedback steps.
    trail = max(1, round(0.1 / dt))
    static = max(1, round(1.0 / dt))
    assert (trail, static) == (5, 50)  # the evasive lane change's 50 Hz feedback
    assert counts["/mptrack/path/actual"] == -(-rows // trail)
    assert counts["/mptrack/scene/road"] == -(-rows // static)
    assert sum(counts.values()) == summary.statistics.message_count


def test_log_time_is_the_simulation_time(run_dir: pathlib.Path) -> None:
    log = read_csv(run_dir / "log.csv")
    times = [
        (m.log_time, d["t"], d["e_lat"])
        for _, c, m, d in messages(run_dir / "run.mcap")
        if c.topic == "/mptrack/errors"
    ]
    assert [t for _, t, _ in times] == list(log["t"])
    assert [e for _, _, e in times] == list(log["e_lat"])
    # Nanoseconds since t = 0, rounded: at most half a nanosecond off.
    assert all(abs(ns - round(t * 1e9)) <= 1 for ns, t, _ in times)


def test_messages_validate_against_the_embedded_schemas(run_dir: pathlib.Path) -> None:
    validators: Dict[int, Any] = {}
    n = 0
    for schema, channel, _, data in messages(run_dir / "run.mcap"):
        if schema.id not in validators:
            validators[schema.id] = validator(schema.data)
        validators[schema.id].validate(data)
        n += 1
    assert n > 0


def test_foxglove_messages_validate_against_foxglove_schemas(run_dir: pathlib.Path) -> None:
    env = os.environ.get("FOXGLOVE_SCHEMAS")
    if not env:
        pytest.skip("FOXGLOVE_SCHEMAS is not set (scripts/test.sh fetches @foxglove/schemas)")
    folder = pathlib.Path(env)
    validators: Dict[str, Any] = {}
    checked: Counter[str] = Counter()
    for schema, _, _, data in messages(run_dir / "run.mcap"):
        if not schema.name.startswith("foxglove."):
            continue
        if schema.name not in validators:
            official = folder / f"{schema.name}.json"
            assert official.exists(), f"no official schema {official}"
            validators[schema.name] = validator(official.read_bytes())
        validators[schema.name].validate(data)
        checked[schema.name] += 1
    assert set(checked) == {"foxglove.SceneUpdate", "foxglove.FrameTransform", "foxglove.PosesInFrame"}
