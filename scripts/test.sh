#!/usr/bin/env bash
# Every test of the project, Rust, C and Python: the README's test command.
#
#   1. cargo test --workspace, then the controller crate's clippy and tests in the portable
#      configuration (`--cfg mptrack_portable`, what an ARM build compiles; target/portable)
#   2. the C API: the CMake examples in examples/c against crates/mptrack-c, plain, under
#      AddressSanitizer + LeakSanitizer and under UndefinedBehaviorSanitizer
#      (scripts/c_api_test.sh; installs CMake with apt-get when missing)
#   3. a venv in target/pyenv (python3.11 if present, else python3) with the tools pinned in
#      scripts/python-requirements.txt
#   4. the wheel, built by maturin and installed into the venv
#   5. Foxglove's official JSON schemas: the npm package @foxglove/schemas at a pinned
#      version and checksum, unpacked into target/foxglove-schemas (never committed), for
#      the run.mcap test
#   6. pytest on crates/mptrack-py/tests, mypy --strict on them and on examples/python, the
#      quick grid of scripts/robustness_envelope.py (docs/robustness.md), and
#      examples/python/closed_loop.py (headless)
#   7. a venv in target/crenv (python3.11) with CommonRoad's tools pinned in
#      scripts/commonroad-requirements.txt: the shipped CommonRoad scenario is regenerated and
#      compared, pytest on tests/commonroad checks mptrack's solutions with them, and
#      scripts/commonroad_sample.py runs every real scenario of tests/commonroad/sample and
#      checks each solution (a table with the time per scenario in target/commonroad-sample)
#   8. the ROS 2 node against real ROS 2 (scripts/ros2_test.sh): a venv in target/ros2env
#      (python3.11) with the ROS 2 Kilted wheels pinned in tests/ros2/requirements.txt,
#      Autoware's message packages built from tests/ros2/msgs (cached in target/ros2msgs),
#      and rclpy playing Autoware around mptrack-ros2 in a network namespace (unshare -n)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
VENV=$TARGET/pyenv

echo "== cargo test --workspace"
cargo test --workspace

echo "== the portable configuration (--cfg mptrack_portable: the code a non-x86-64 target compiles)"
# Its own target folder, so that the flag does not rebuild the main one.
RUSTFLAGS="--cfg mptrack_portable" CARGO_TARGET_DIR=$TARGET/portable \
    cargo clippy -p mptrack --all-targets --features clarabel -- -D warnings
RUSTFLAGS="--cfg mptrack_portable" CARGO_TARGET_DIR=$TARGET/portable \
    cargo test -p mptrack --features clarabel

echo "== C API (scripts/c_api_test.sh)"
bash scripts/c_api_test.sh

echo "== Python venv ($VENV)"
PY=$(command -v python3.11 || command -v python3)
REQ=scripts/python-requirements.txt
STAMP=$VENV/.requirements
if [ ! -x "$VENV/bin/python" ] || ! cmp -s "$REQ" "$STAMP"; then
    rm -rf "$VENV"
    "$PY" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQ"
    cp "$REQ" "$STAMP"
fi

echo "== wheel (maturin build --release)"
WHEELS=$TARGET/wheels
rm -rf "$WHEELS"
"$VENV/bin/maturin" build --release -m crates/mptrack-py/Cargo.toml -o "$WHEELS" \
    --interpreter "$VENV/bin/python"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall \
    --no-deps "$WHEELS"/mptrack-*.whl

# Node.js and npm unpack @foxglove/schemas: its JSON schemas are a JavaScript module, one
# export per type, written out here as `<title>.json` (foxglove.SceneUpdate.json, ...).
FOXGLOVE_SCHEMAS_VERSION=2.1.0
FOXGLOVE_SCHEMAS_SHA256=c6d2746e10bbb451a680307b6e5ec3b186de3263df2a41869a7757b3042fcbf0
FGS=$TARGET/foxglove-schemas/$FOXGLOVE_SCHEMAS_VERSION
echo "== Foxglove's JSON schemas (@foxglove/schemas@$FOXGLOVE_SCHEMAS_VERSION) in $FGS"
if [ ! -f "$FGS/.done" ]; then
    for tool in npm node; do
        command -v "$tool" >/dev/null || { echo "$tool is needed for the run.mcap test" >&2; exit 1; }
    done
    rm -rf "$FGS"
    mkdir -p "$FGS/json"
    TGZ=$(cd "$FGS" && npm pack --silent "@foxglove/schemas@$FOXGLOVE_SCHEMAS_VERSION")
    echo "$FOXGLOVE_SCHEMAS_SHA256  $FGS/$TGZ" | sha256sum --check --quiet
    tar -xzf "$FGS/$TGZ" -C "$FGS"
    node -e '
        const fs = require("fs");
        const [index, out] = process.argv.slice(1);
        for (const s of Object.values(require(index))) {
            fs.writeFileSync(`${out}/${s.title}.json`, JSON.stringify(s));
        }' "$FGS/package/dist/jsonschema/index.js" "$FGS/json"
    touch "$FGS/.done"
fi
export FOXGLOVE_SCHEMAS=$FGS/json

echo "== pytest"
# The tests compare against the binary: build it (a no-op after cargo test).
cargo build --quiet -p mptrack-cli
export MPTRACK_BIN=$TARGET/debug/mptrack
set +e
(cd crates/mptrack-py && "$VENV/bin/python" -m pytest -q -p no:cacheprovider tests)
rc=$?
set -e
case $rc in
    0) ;;
    5) echo "pytest collected no tests" >&2; exit 1 ;;
    *) echo "pytest failed (exit $rc)" >&2; exit "$rc" ;;
esac

echo "== mypy --strict (the stubs against the tests and examples/python)"
"$VENV/bin/python" -m mypy --strict --config-file crates/mptrack-py/pyproject.toml \
    crates/mptrack-py/tests examples/python

echo "== scripts/robustness_envelope.py --quick (docs/robustness.md)"
"$VENV/bin/python" scripts/robustness_envelope.py --quick --bin "$MPTRACK_BIN" --out "$TARGET/envelope-quick"
grep -q "| lane_change | kinematic | untold | 0.05 |" "$TARGET/envelope-quick/envelope.md"

echo "== examples/python/closed_loop.py"
mkdir -p out
MPLBACKEND=Agg "$VENV/bin/python" examples/python/closed_loop.py --out out/closed_loop.png

echo "== CommonRoad venv ($TARGET/crenv)"
CRENV=$TARGET/crenv
CRPY=$(command -v python3.11) || { echo "python3.11 is needed for the CommonRoad tests" >&2; exit 1; }
CRREQ=scripts/commonroad-requirements.txt
CRSTAMP=$CRENV/.requirements
if [ ! -x "$CRENV/bin/python" ] || ! cmp -s "$CRREQ" "$CRSTAMP"; then
    rm -rf "$CRENV"
    "$CRPY" -m venv "$CRENV"
    "$CRENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$CRREQ"
    cp "$CRREQ" "$CRSTAMP"
fi

# The mptrack wheel built above (abi3), without its dependencies (the crenv pins numpy), for
# tests/commonroad/test_multibody.py: the controller against CommonRoad's multi-body car.
"$CRENV/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall \
    --no-deps "$WHEELS"/mptrack-*.whl

echo "== CommonRoad scenario (scripts/make_commonroad_scenario.py --check)"
"$CRENV/bin/python" scripts/make_commonroad_scenario.py --check

echo "== pytest tests/commonroad (CommonRoad's drivability checker on mptrack's solutions)"
set +e
"$CRENV/bin/python" -m pytest -q -p no:cacheprovider tests/commonroad
rc=$?
set -e
case $rc in
    0) ;;
    5) echo "pytest collected no CommonRoad tests" >&2; exit 1 ;;
    *) echo "CommonRoad pytest failed (exit $rc)" >&2; exit "$rc" ;;
esac

echo "== CommonRoad sample (scripts/commonroad_sample.py: tests/commonroad/sample, each solution through the drivability checker)"
# Every scenario of the sample: no crash or timeout, no goal missed silently, every refusal
# named, every solved one valid for CommonRoad's checker (KS and ST) or rejected exactly as
# tests/commonroad/known_invalid.tsv says, and at least
# CR_MIN_SOLVED solved (the count measured when the stage was added; raise it as the
# reader learns more). The table, with the time per scenario: $TARGET/commonroad-sample.
CR_MIN_SOLVED=2
"$CRENV/bin/python" scripts/commonroad_sample.py --bin "$MPTRACK_BIN" \
    --out "$TARGET/commonroad-sample" --check --timeout 300 --min-solved "$CR_MIN_SOLVED"

echo "== ROS 2 node (scripts/ros2_test.sh)"
bash scripts/ros2_test.sh
