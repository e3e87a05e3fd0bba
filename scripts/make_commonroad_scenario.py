#!/usr/bin/env python3
"""Writes scenarios/commonroad/curved_lane_change.xml with commonroad-io.

Usage: make_commonroad_scenario.py          write the file
       make_commonroad_scenario.py --check  regenerate in memory and compare with the
                                            committed file (exit status 1 on a mismatch)

Needs the pinned CommonRoad tools (scripts/commonroad-requirements.txt; scripts/test.sh
installs them into $TARGET/crenv). The file is written by commonroad-io's own writer and
validated against the CommonRoad 2020a XML schema (check_validity), so it is valid
CommonRoad by construction.

The scenario (all lengths in m, speeds in m/s, angles in rad, time steps of 0.1 s):

  road       two lanes of 3.5 m in the same direction; the right road edge (the reference
             line, arc length sigma) runs from (0, 0) along +x: a 40 m straight, a left arc
             of radius R = 300 m over 0.8 rad (240 m), a 260 m straight (540 m in all).
             Each lane is cut into four lanelets at sigma = 40, 160, 280 m (the arc in two
             halves): right lane 1-4, left lane 5-8; successors along the lane, left and
             right neighbours in the same direction.
  host       the planning problem's initial state: centre of gravity (CoG) of the BMW 320i
             (CommonRoad vehicle 2, l_r = 1.4227 m from the rear axle to the CoG) with the
             rear axle at sigma = 10 m, 1.75 m left of the edge (right lane centre), along
             the road, 20 m/s, time step 0.
  van        a static obstacle (parked vehicle) 5.5 x 2.1 m centred at sigma = 150 m,
             1.2 m left of the edge: it blocks most of the right lane, on the arc.
  car        a dynamic obstacle 4.8 x 1.9 m in the left lane (centre 5.25 m left of the
             edge), CoG at sigma = 20 m at time step 0 (beside the host's front), driving
             along the lane centre at a constant 24 m/s: it overtakes the host, which must
             merge behind it with its time headway before reaching the van; its trajectory
             covers time steps 1..250 (25 s; beyond the road's end it goes on straight).
  goal       the left lane's third lanelet (7, sigma = 160..280 m, the second half of the
             arc) between time steps 50 and 150 (5..15 s), at 10..30 m/s: reaching it
             needs the lane change.

The positions of the lane centre-line offsets are exact on the arc; the bounds are
polylines with vertices every 2 m of reference arc length (chord sagitta under 2 mm).
"""

import argparse
import math
import os
import sys
import tempfile

import numpy as np
from lxml import etree

from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
from commonroad.common.util import Interval
from commonroad.geometry.shape import Rectangle
from commonroad.planning.goal import GoalRegion
from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
from commonroad.scenario.scenario import Location, Scenario, ScenarioID, Tag
from commonroad.scenario.state import CustomState, InitialState
from commonroad.scenario.trajectory import Trajectory

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "scenarios", "commonroad", "curved_lane_change.xml")

# The file's `date` attribute: commonroad-io writes today's date; a fixed one keeps the
# file reproducible.
FIXED_DATE = "2026-12-16"

DT = 0.1
LANE_WIDTH = 3.5
LANES = 2
STRAIGHT_IN = 40.0
RADIUS = 300.0
ARC_ANGLE = 0.8
STRAIGHT_OUT = 260.0
CUTS = [0.0, STRAIGHT_IN, STRAIGHT_IN + RADIUS * ARC_ANGLE / 2, STRAIGHT_IN + RADIUS * ARC_ANGLE,
        STRAIGHT_IN + RADIUS * ARC_ANGLE + STRAIGHT_OUT]
VERTEX_STEP = 2.0

# CommonRoad vehicle 2 (BMW 320i): rear axle to CoG (parameters_vehicle2: b).
L_R = 1.4227170936

HOST_SIGMA_REAR = 10.0
HOST_SPEED = 20.0
VAN = dict(sigma=150.0, offset=1.2, length=5.5, width=2.1)
CAR = dict(sigma=20.0, offset=5.25, length=4.8, width=1.9, speed=24.0)
CAR_STEPS = 250
GOAL_LANELET = 7
GOAL_STEPS = (50, 150)
GOAL_SPEED = (10.0, 30.0)


def reference_pose(sigma):
    """(x, y, heading) of the right road edge at arc length sigma (exact)."""
    if sigma <= STRAIGHT_IN:
        return sigma, 0.0, 0.0
    arc_len = RADIUS * ARC_ANGLE
    if sigma <= STRAIGHT_IN + arc_len:
        phi = (sigma - STRAIGHT_IN) / RADIUS
        return STRAIGHT_IN + RADIUS * math.sin(phi), RADIUS * (1.0 - math.cos(phi)), phi
    x_end = STRAIGHT_IN + RADIUS * math.sin(ARC_ANGLE)
    y_end = RADIUS * (1.0 - math.cos(ARC_ANGLE))
    d = sigma - STRAIGHT_IN - arc_len
    return x_end + d * math.cos(ARC_ANGLE), y_end + d * math.sin(ARC_ANGLE), ARC_ANGLE


def world(sigma, offset):
    """The point `offset` left of the reference line at arc length sigma, and the heading."""
    x, y, h = reference_pose(sigma)
    return np.array([x - offset * math.sin(h), y + offset * math.cos(h)]), h


def polyline(s0, s1, offset):
    n = max(1, math.ceil((s1 - s0) / VERTEX_STEP - 1e-9))
    return np.array([world(s0 + (s1 - s0) * k / n, offset)[0] for k in range(n + 1)])


def lanelet_id(lane, column):
    return 1 + lane * (len(CUTS) - 1) + column


def build():
    net = LaneletNetwork()
    columns = len(CUTS) - 1
    for lane in range(LANES):
        for c in range(columns):
            s0, s1 = CUTS[c], CUTS[c + 1]
            right = polyline(s0, s1, lane * LANE_WIDTH)
            left = polyline(s0, s1, (lane + 1) * LANE_WIDTH)
            centre = 0.5 * (left + right)
            net.add_lanelet(Lanelet(
                left, centre, right, lanelet_id(lane, c),
                predecessor=[lanelet_id(lane, c - 1)] if c > 0 else [],
                successor=[lanelet_id(lane, c + 1)] if c + 1 < columns else [],
                adjacent_left=lanelet_id(lane + 1, c) if lane + 1 < LANES else None,
                adjacent_left_same_direction=True if lane + 1 < LANES else None,
                adjacent_right=lanelet_id(lane - 1, c) if lane > 0 else None,
                adjacent_right_same_direction=True if lane > 0 else None,
                lanelet_type={LaneletType.HIGHWAY},
            ))

    sid = ScenarioID(country_id="ZAM", map_name="CurvedLaneChange", map_id=1,
                     configuration_id=1, obstacle_behavior="T", prediction_id=1)
    scenario = Scenario(DT, scenario_id=sid)
    scenario.add_objects(net)

    pos, h = world(VAN["sigma"], VAN["offset"])
    scenario.add_objects(StaticObstacle(
        101, ObstacleType.PARKED_VEHICLE, Rectangle(VAN["length"], VAN["width"]),
        InitialState(position=pos, orientation=h, velocity=0.0, yaw_rate=0.0,
                     slip_angle=0.0, time_step=0, acceleration=0.0)))

    def car_state(k, cls):
        p, hh = world(CAR["sigma"] + CAR["speed"] * k * DT, CAR["offset"])
        return cls(position=p, orientation=hh, velocity=CAR["speed"], time_step=k,
                   **({"yaw_rate": 0.0, "slip_angle": 0.0, "acceleration": 0.0}
                      if cls is InitialState else {}))

    car_shape = Rectangle(CAR["length"], CAR["width"])
    states = [car_state(k, CustomState) for k in range(1, CAR_STEPS + 1)]
    scenario.add_objects(DynamicObstacle(
        102, ObstacleType.CAR, car_shape, car_state(0, InitialState),
        TrajectoryPrediction(Trajectory(1, states), car_shape)))

    rear, h = world(HOST_SIGMA_REAR, 0.5 * LANE_WIDTH)
    cog = rear + L_R * np.array([math.cos(h), math.sin(h)])
    initial = InitialState(position=cog, orientation=h, velocity=HOST_SPEED, yaw_rate=0.0,
                           slip_angle=0.0, time_step=0, acceleration=0.0)
    goal_lanelet = net.find_lanelet_by_id(GOAL_LANELET)
    goal_state = CustomState(time_step=Interval(*GOAL_STEPS), velocity=Interval(*GOAL_SPEED),
                             position=goal_lanelet.polygon)
    goal = GoalRegion([goal_state], lanelets_of_goal_position={0: [GOAL_LANELET]})
    problems = PlanningProblemSet([PlanningProblem(1, initial, goal)])
    return scenario, problems


def render():
    """The file's bytes."""
    scenario, problems = build()
    writer = CommonRoadFileWriter(
        scenario, problems, author="mptrack", affiliation="mptrack",
        source="scripts/make_commonroad_scenario.py",
        tags={Tag.HIGHWAY, Tag.MULTI_LANE, Tag.LANE_CHANGE, Tag.EVASIVE},
        location=Location())
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "s.xml")
        writer.write_to_file(path, OverwriteExistingFile.ALWAYS, check_validity=True)
        tree = etree.parse(path)
    root = tree.getroot()
    root.set("date", FIXED_DATE)
    # The tags are a Python set, written in hash order: sort them.
    tags = root.find("scenarioTags")
    tags[:] = sorted(tags, key=lambda e: e.tag)
    etree.indent(tree, space="  ")
    return etree.tostring(tree, pretty_print=True, xml_declaration=True, encoding="utf-8")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true",
                    help="compare with the committed file instead of writing it")
    args = ap.parse_args()
    data = render()
    if args.check:
        with open(OUT, "rb") as f:
            if f.read() != data:
                print(f"{OUT} differs from what this script generates", file=sys.stderr)
                return 1
        print(f"{OUT} is up to date")
        return 0
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "wb") as f:
        f.write(data)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
