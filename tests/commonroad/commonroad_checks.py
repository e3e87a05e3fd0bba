"""CommonRoad's drivability checker on one solution of one scenario: feasibility for the
solution's vehicle model, collisions with the scenario's obstacles, the road boundary and
the goal (commonroad_dc.feasibility.solution_checker's checks, with the road-boundary check
made safe, below).

As a program (what scripts/commonroad_sample.py runs, one process per solution, so that a
fault of the checker's C++ bindings ends only that check):

    python commonroad_checks.py SCENARIO.xml SOLUTION.xml   # prints one JSON object

prints `{"verdict": "valid"}` or `{"verdict": "collision, road", "details": {...}}`: the
failed checks in the order problems (a solution for every planning problem), start (each
starts at its initial state), feasibility, collision, road, goal (`reader` when a file
cannot be read).
"""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np

from commonroad.common.file_reader import CommonRoadFileReader
from commonroad.common.solution import CommonRoadSolutionReader
from commonroad.geometry.shape import Polygon, ShapeGroup
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.obstacle import ObstacleType, StaticObstacle
from commonroad.scenario.state import InitialState
from commonroad_dc.boundary.boundary import create_road_boundary_obstacle
from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import (
    create_collision_object,
)
from commonroad_dc.feasibility import solution_checker as sc
from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics
from commonroad_dc.pycrcc import CollisionChecker

CHECKS = ("problems", "start", "feasibility", "collision", "road", "goal")


def ego_occupancy(pps):
    """The ego vehicle's occupancy over its trajectory, as the checker's collision object."""
    dyn = VehicleDynamics.from_model(pps.vehicle_model, pps.vehicle_type)
    return create_collision_object(TrajectoryPrediction(pps.trajectory, dyn.shape))


def shoelace(v) -> float:
    """The signed area of the polygon with vertices `v` (n x 2) [m^2]."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def boundary_collides(scenario_obj, pps) -> bool:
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
    vertices = [np.array([[float(c) for c in v] for v in t.vertices()], dtype=float)
                for t in parts]
    # Degenerate triangles (three collinear or repeated vertices, found on ITA_Foggia-6_1)
    # crash the collision object's polygon triangulation (SIGSEGV): they cover no area, so
    # leaving them out changes no verdict.
    vertices = [v for v in vertices if len(v) >= 3 and abs(shoelace(v)) > 1e-9]
    road_bound = StaticObstacle(
        obstacle_id=scenario_obj.generate_object_id(), obstacle_type=ObstacleType.ROAD_BOUNDARY,
        obstacle_shape=ShapeGroup([Polygon(v) for v in vertices]),
        initial_state=InitialState(position=np.array([0.0, 0.0]), orientation=0.0, time_step=0))
    checker = CollisionChecker()
    checker.add_collision_object(create_collision_object(road_bound))
    hit = checker.collide(ego_occupancy(pps))
    del parts, triangles
    return bool(hit)


def checks(scenario_path: str, solution_path: str) -> dict[str, str]:
    """Each check's failure, by name (an empty dict: the solution is valid)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario_obj, pp_set = CommonRoadFileReader(scenario_path).open()
            solution = CommonRoadSolutionReader.open(solution_path)
    except Exception as e:  # noqa: BLE001 - any reader failure is the verdict
        return {"reader": f"{type(e).__name__}: {e}"}
    failed: dict[str, str] = {}
    try:
        sc.solved_all_problems(pp_set, solution)
    except Exception as e:  # noqa: BLE001
        failed["problems"] = f"{type(e).__name__}: {e}"
    try:
        sc.starts_at_correct_state(solution, pp_set)
    except Exception as e:  # noqa: BLE001
        failed["start"] = f"{type(e).__name__}: {e}"
    try:
        results = sc.solution_feasible(solution, scenario_obj.dt, pp_set)
        bad = [str(k) for k, r in results.items() if not r[0]]
        if bad:
            failed["feasibility"] = f"infeasible for planning problem {', '.join(bad)}"
    except Exception as e:  # noqa: BLE001
        failed["feasibility"] = f"{type(e).__name__}: {e}"
    try:
        if sc.obstacle_collision(scenario_obj, pp_set, solution):
            failed["collision"] = "collides with an obstacle"
    except sc.CollisionException as e:
        failed["collision"] = f"collides with an obstacle: {e}"
    except Exception as e:  # noqa: BLE001
        failed["collision"] = f"{type(e).__name__}: {e}"
    for pps in solution.planning_problem_solutions:
        try:
            if boundary_collides(scenario_obj, pps):
                failed["road"] = (f"planning problem {pps.planning_problem_id} leaves the "
                                  "road boundary")
        except Exception as e:  # noqa: BLE001
            failed["road"] = f"{type(e).__name__}: {e}"
    try:
        if not sc.goal_reached(scenario_obj, pp_set, solution):
            failed["goal"] = "goal not reached"
    except sc.GoalNotReachedException as e:
        failed["goal"] = f"goal not reached: {e}"
    except Exception as e:  # noqa: BLE001
        failed["goal"] = f"{type(e).__name__}: {e}"
    return failed


def verdict(failed: dict[str, str]) -> str:
    if not failed:
        return "valid"
    return ", ".join(k for k in ("reader",) + CHECKS if k in failed)


def main() -> int:
    scenario_path, solution_path = sys.argv[1:3]
    failed = checks(scenario_path, solution_path)
    print(json.dumps({"verdict": verdict(failed), "details": failed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
