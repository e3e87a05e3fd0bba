"""The solutions `mptrack run` writes for a CommonRoad scenario, checked by CommonRoad's
own tools (commonroad-io's readers and commonroad-drivability-checker's feasibility,
collision, road-boundary and goal checks), and broken solutions that the same checks
reject.

Run by scripts/test.sh in $TARGET/crenv (scripts/commonroad-requirements.txt). The binary is
$MPTRACK_BIN (default target/debug/mptrack).
"""

import copy
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from commonroad.common.file_reader import CommonRoadFileReader
from commonroad.common.solution import CommonRoadSolutionReader, VehicleModel
from commonroad.geometry.shape import Polygon, ShapeGroup
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.obstacle import ObstacleType, StaticObstacle
from commonroad.scenario.state import InitialState
import commonroad_dc.feasibility.feasibility_checker as fc
from commonroad_dc.boundary.boundary import create_road_boundary_obstacle
from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import (
    create_collision_checker,
    create_collision_object,
)
from commonroad_dc.feasibility import solution_checker as sc
from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics
from commonroad_dc.pycrcc import CollisionChecker

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "commonroad" / "curved_lane_change.xml"
BIN = os.environ.get("MPTRACK_BIN", str(ROOT / "target" / "debug" / "mptrack"))

# The lateral shift that puts the executed trajectory one lane to the right (m): the lane
# width of the shipped scenario.
LANE_WIDTH = 3.5
# A jump that no vehicle makes in one 0.1 s step at 20 m/s (m): 1 m is 50 times the
# feasibility checker's 2 cm position tolerance.
JUMP = 1.0


def run(tmp_path_factory, model):
    out = tmp_path_factory.mktemp(f"cr_{model}")
    proc = subprocess.run(
        [BIN, "run", str(SCENARIO), "--out", str(out), "--commonroad-model", model],
        capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    path = out / "solution.xml"
    assert path.is_file(), f"no solution.xml in {out}: {proc.stdout}\n{proc.stderr}"
    return CommonRoadSolutionReader.open(str(path))


@pytest.fixture(scope="session")
def scenario():
    return CommonRoadFileReader(str(SCENARIO)).open()


@pytest.fixture(scope="session")
def ks(tmp_path_factory):
    return run(tmp_path_factory, "ks")


@pytest.fixture(scope="session")
def st(tmp_path_factory):
    return run(tmp_path_factory, "st")


def trajectory_of(solution):
    (pps,) = solution.planning_problem_solutions
    return pps


def boundary_collides(scenario_obj, solution):
    """The road-boundary check of commonroad_dc's solution checker (`boundary_collision`):
    the area around the road, cut into triangles, as one static obstacle of polygons, against
    the ego vehicle's occupancy. Two changes: the triangles are commonroad_dc's axis-aligned
    triangulation (`aligned_triangulation`, built by pycrcc) instead of `triangulation`,
    which needs the non-free package `triangle`; and their vertices are copied out of the
    C++ objects (with the triangles kept alive) before polygons are built from them:
    building them straight from `vertices()` can crash the interpreter (SIGSEGV) on long
    curved roads, a reference-counting fault in the bindings."""
    triangles = create_road_boundary_obstacle(
        scenario_obj, method="aligned_triangulation", axis="auto",
        return_scenario_obstacle=False)
    parts = triangles.unpack()
    vertices = [np.array([[float(c) for c in v] for v in t.vertices()], dtype=float) for t in parts]
    road_bound = StaticObstacle(
        obstacle_id=scenario_obj.generate_object_id(), obstacle_type=ObstacleType.ROAD_BOUNDARY,
        obstacle_shape=ShapeGroup([Polygon(v) for v in vertices]),
        initial_state=InitialState(position=np.array([0.0, 0.0]), orientation=0.0, time_step=0))
    checker = CollisionChecker()
    checker.add_collision_object(create_collision_object(road_bound))
    pps = trajectory_of(solution)
    dyn = VehicleDynamics.from_model(pps.vehicle_model, pps.vehicle_type)
    ego = create_collision_object(TrajectoryPrediction(pps.trajectory, dyn.shape))
    hit = checker.collide(ego)
    del parts, triangles
    return hit


def obstacle_collides(scenario_obj, solution):
    pps = trajectory_of(solution)
    dyn = VehicleDynamics.from_model(pps.vehicle_model, pps.vehicle_type)
    ego = create_collision_object(TrajectoryPrediction(pps.trajectory, dyn.shape))
    return create_collision_checker(scenario_obj).collide(ego)


def feasible(solution, dt):
    pps = trajectory_of(solution)
    dyn = VehicleDynamics.from_model(pps.vehicle_model, pps.vehicle_type)
    ok, _ = fc.trajectory_feasibility(pps.trajectory, dyn, dt)
    return ok


def modified(solution, change):
    """A deep copy of the solution with `change(index, state)` applied to every state."""
    broken = copy.deepcopy(solution)
    for i, s in enumerate(trajectory_of(broken).trajectory.state_list):
        change(i, s)
    return broken


# ----------------------------------------------------------------------------------------
# The solutions mptrack writes pass


@pytest.mark.parametrize("which", ["ks", "st"])
def test_solution_is_feasible_for_its_vehicle_model(request, scenario, which):
    sc_obj, pps = scenario
    solution = request.getfixturevalue(which)
    assert trajectory_of(solution).vehicle_model == {"ks": VehicleModel.KS, "st": VehicleModel.ST}[which]
    results = sc.solution_feasible(solution, sc_obj.dt, pps)
    assert all(r[0] for r in results.values())


def test_states_lie_on_the_time_grid_and_start_at_the_initial_state(scenario, ks):
    sc_obj, pps = scenario
    states = trajectory_of(ks).trajectory.state_list
    steps = [s.time_step for s in states]
    assert steps == list(range(steps[0], steps[0] + len(steps)))
    assert sc.starts_at_correct_state(ks, pps)
    assert sc.solved_all_problems(pps, ks)


def test_no_collision_with_the_obstacles(scenario, ks):
    sc_obj, pps = scenario
    assert sc.obstacle_collision(sc_obj, pps, ks) is False


def test_stays_on_the_road(scenario, ks):
    sc_obj, pps = scenario
    assert not boundary_collides(sc_obj, ks)


def test_goal_is_reached(scenario, ks):
    sc_obj, pps = scenario
    assert sc.goal_reached(sc_obj, pps, ks)


# ----------------------------------------------------------------------------------------
# Broken solutions fail the same checks


def test_a_jump_in_position_is_infeasible(scenario, ks):
    sc_obj, _ = scenario
    n = len(trajectory_of(ks).trajectory.state_list)

    def jump(i, s):
        if i >= n // 2:
            s.position = s.position + np.array([JUMP, 0.0])

    assert not feasible(modified(ks, jump), sc_obj.dt)


def test_driving_one_lane_to_the_right_hits_the_van_and_leaves_the_road(scenario, ks):
    sc_obj, pps = scenario

    def shift(_, s):
        o = s.orientation
        s.position = s.position - LANE_WIDTH * np.array([-math.sin(o), math.cos(o)])

    broken = modified(ks, shift)
    assert obstacle_collides(sc_obj, broken)
    with pytest.raises(sc.CollisionException):
        sc.obstacle_collision(sc_obj, pps, broken)
    assert boundary_collides(sc_obj, broken)


def test_a_late_arrival_misses_the_goal(scenario, ks):
    sc_obj, pps = scenario
    # Every state 200 steps (20 s) later: past the goal's time interval.
    broken = modified(ks, lambda _, s: setattr(s, "time_step", s.time_step + 200))
    with pytest.raises(sc.GoalNotReachedException):
        sc.goal_reached(sc_obj, pps, broken)
