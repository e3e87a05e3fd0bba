#!/usr/bin/env python3
"""mptrack's controller in closed loop with CommonRoad's multi-body BMW 320i (issue 16).

The car is `vehiclemodels.vehicle_dynamics_mb` with `parameters_vehicle2()` (the BMW 320i)
of the pinned `commonroad-vehicle-models` (scripts/commonroad-requirements.txt): 29 states,
sprung and unsprung masses, suspension, four wheels with their spin and Pacejka's combined
slip tyres. Its inputs are the steering velocity [rad/s] and the longitudinal acceleration
[m/s^2]; this script puts the project's actuators in front of it (what the single-track
plant of crates/mptrack-sim/src/plant/ does), integrated with the MB state by classical RK4
at H = 1 ms under a zero-order hold of the command:

  delta_in -> clip to the BMW's steering angle limits (+-1.066 rad)
           -> first-order lag: rate = lambda_1 / f (delta_in - delta), f the lag factor
           -> clip the rate to +-r_max                 -> the MB's steering velocity
  alpha_in -> first-order lag a_r' = lambda_2 (alpha_in - a_r)   -> the MB's acceleration

lambda_1, lambda_2 are the scenario's `vehicle.steer_lag`, `vehicle.accel_lag` (4 and
2.5 1/s), r_max is the case's rate limit, also written into the parameters' own
`steering.v_min/v_max` (the MB clips there too). CommonRoad's BMW has 0.4 rad/s; the
nominal case takes the project plant's default, 0.6 rad/s, so that 0.4 is a variation. An
untold dead time d delays both commands by a FIFO: a command sent at t_k acts from t_k + d.

What the controller measures, as the single-track plant reports it: the rear-axle pose
(s, y) = CG - b (cos psi, sin psi) with b the CG-to-rear-axle distance, theta = psi, the
MB's steering angle delta, v = the body-frame longitudinal velocity v_x and alpha = v_x'
at the state and the applied input; with the scenario's sensor noise on delta and alpha
(`[plant.noise]`, defaults 0.002 rad and 0.1 m/s^2; numpy's generator, seed 1: not the Rust
sensor's draws). The controller is told the BMW's wheelbase a + b = 2.579 m; the rest is the
scenario's, with `feedback.decouple_progress = false` (a car on tyres, docs/robustness.md
section 7). Pure pursuit is mptrack's own baseline (`controller.scheme = "pure_pursuit"`)
on the same configuration, box and noise.

Per case and scheme: lateral RMS and max of the rear axle to the time-indexed reference
[m] (the path-frame e_lat of `mptrack run`), and whether the car spun: the CG's sideslip
|beta| > SPIN_SIDESLIP or the heading more than 90 deg off the reference's. A run stops at a
spin (its figures are up to then).

    target/crenv/bin/python scripts/multibody.py --out docs/img/robustness   # ~10 min, 2 jobs

writes multibody.csv, multibody.md and (with matplotlib) multibody.svg, ISO 3888-1 against
time. Needs the `mptrack` wheel installed in that venv
(`pip install --no-deps target/wheels/mptrack-*.whl`).
"""

from __future__ import annotations

import argparse
import collections
import csv
import dataclasses
import math
import pathlib
import sys
import tomllib
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Deque, Dict, List, Optional, Tuple

import numpy as np

import mptrack
from vehiclemodels.init_mb import init_mb
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: RK4 step of the MB model and its actuators [s]. The stiffest modes at these speeds are
#: the wheel spin (time constant ~5 ms) and the unsprung masses on the tyre springs (about
#: 70 rad/s): 1 ms is well inside RK4's stability region; the lateral RMS moves by at most
#: 5e-6 m at 0.5 ms (docs/robustness.md).
H = 1e-3

#: Sideslip of the CG beyond which the car has spun [rad] (11.5 deg). A car in control at
#: these manoeuvres' lateral accelerations (<= 8.6 m/s^2) stays below about 3 deg.
SPIN_SIDESLIP = 0.2

#: Heading error to the reference beyond which the car has spun [rad].
SPIN_HEADING = math.pi / 2

MANOEUVRES = {
    "iso3888_1": ROOT / "scenarios" / "iso3888_1_60kmh.toml",
    "evasive": ROOT / "scenarios" / "evasive_lane_change.toml",
    "curve_r100": ROOT / "scenarios" / "curve_r100.toml",
}

#: The nominal actuator's rate limit [rad/s]: the project plant's default `plant.max_steer_rate`.
NOMINAL_RATE = 0.6


@dataclasses.dataclass(frozen=True)
class Case:
    """A plant variation (and whether the controller is told the rate limit)."""

    name: str
    rate: float = NOMINAL_RATE  # actuator steering rate limit [rad/s]
    delay: float = 0.0  # untold dead time on both commands [s]
    lag_factor: float = 1.0  # the steering lag's time constant times the model's [-]
    told_rate: bool = False  # vehicle.max_steer_rate = rate (the plan and command respect it)
    grip: float = 1.0  # the tyres' peak friction p_dx1, p_dy1 times the BMW's (a diagnostic) [-]
    suspension: float = 1.0  # the springs and dampers K_s*, K_sd* times the BMW's (a diagnostic) [-]


CASES = [
    Case("nominal"),
    Case("rate 0.4 rad/s", rate=0.4),
    Case("rate 0.4 rad/s, told", rate=0.4, told_rate=True),
    Case("untold 50 ms", delay=0.05),
    Case("untold 100 ms", delay=0.1),
    Case("lag x 1.3", lag_factor=1.3),
    Case("lag x 0.7", lag_factor=0.7),
    # Not variations of the issue: the causes of the ISO 3888-1 spin (docs/robustness.md).
    Case("tyre grip x 1.2", grip=1.2),
    Case("suspension x 3", suspension=3.0),
]

SCHEMES = ["full", "pure_pursuit"]


@dataclasses.dataclass
class Result:
    manoeuvre: str
    case: str
    scheme: str
    rms_lat: float  # [m]
    max_lat: float  # [m]
    spun: bool
    t_spin: Optional[float]  # [s]
    max_sideslip: float  # [rad]
    max_yaw_rate: float  # [rad/s]
    max_steer: float  # largest |delta| of the car [rad]
    max_ay: float  # largest |lateral acceleration| of the sprung mass [m/s^2]
    resets: int
    saturated: int  # steps whose command was clipped to the box
    t_end: float  # [s] time the run reached
    #: (t [s], e_lat [m], sideslip [rad], delta [rad]) per step, for the plot
    trace: List[Tuple[float, float, float, float]] = dataclasses.field(default_factory=list)


class MultiBodyCar:
    """The MB BMW 320i with the actuators of the module doc; `advance` integrates it."""

    def __init__(self, x0: np.ndarray, cfg: Dict[str, Any], case: Case) -> None:
        p = parameters_vehicle2()
        p.steering.v_min, p.steering.v_max = -case.rate, case.rate
        p.tire.p_dx1 *= case.grip
        p.tire.p_dy1 *= case.grip
        for k in ("K_sf", "K_sr", "K_sdf", "K_sdr"):
            setattr(p, k, getattr(p, k) * case.suspension)
        self.p = p
        vehicle = cfg.get("vehicle", {})
        self.lam1 = vehicle.get("steer_lag", 4.0) / case.lag_factor
        self.lam2 = vehicle.get("accel_lag", 2.5)
        self.rate = case.rate
        s, y, theta, delta, v = (float(x0[i]) for i in range(5))
        # The rear-axle pose of the reference to the CG.
        self.x = init_mb([s + p.b * math.cos(theta), y + p.b * math.sin(theta), delta, v,
                          theta, 0.0, 0.0], p)
        self.a_r = 0.0
        self.t = 0.0
        self.delay = case.delay
        self.fifo: Deque[Tuple[float, Tuple[float, float]]] = collections.deque()
        self.u = (delta, 0.0)  # the command the actuators hold before the first release
        self.a_y = 0.0  # lateral acceleration of the sprung mass at the last `state` [m/s^2]

    def _mb_input(self, x: List[float], a_r: float, u: Tuple[float, float]) -> List[float]:
        p = self.p
        d_in = min(max(u[0], p.steering.min), p.steering.max)
        rate = min(max(self.lam1 * (d_in - x[2]), -self.rate), self.rate)
        return [rate, a_r]

    def _rhs(self, x: List[float], a_r: float, u: Tuple[float, float]) -> Tuple[List[float], float]:
        f = vehicle_dynamics_mb(x, self._mb_input(x, a_r, u), self.p)
        return f, self.lam2 * (u[1] - a_r)

    def _rk4(self, u: Tuple[float, float]) -> None:
        x, a, h = self.x, self.a_r, H
        k1, l1 = self._rhs(x, a, u)
        k2, l2 = self._rhs([xi + 0.5 * h * ki for xi, ki in zip(x, k1)], a + 0.5 * h * l1, u)
        k3, l3 = self._rhs([xi + 0.5 * h * ki for xi, ki in zip(x, k2)], a + 0.5 * h * l2, u)
        k4, l4 = self._rhs([xi + h * ki for xi, ki in zip(x, k3)], a + h * l3, u)
        self.x = [xi + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                  for xi, a1, a2, a3, a4 in zip(x, k1, k2, k3, k4)]
        self.a_r = a + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)

    def advance(self, command: np.ndarray, dt: float) -> None:
        """Holds `command` (sent now) for `dt`, through the dead-time FIFO."""
        self.fifo.append((self.t + self.delay, (float(command[0]), float(command[1]))))
        for _ in range(round(dt / H)):
            while self.fifo and self.fifo[0][0] <= self.t + 0.5 * H:
                self.u = self.fifo.popleft()[1]
            self._rk4(self.u)
            self.t += H

    def state(self) -> np.ndarray:
        """`[s, y, theta, delta, v, alpha]` of the rear axle (module doc)."""
        x, p = self.x, self.p
        psi = x[4]
        f, _ = self._rhs(list(x), self.a_r, self.u)
        self.a_y = f[10] + x[5] * x[3]
        return np.array([x[0] - p.b * math.cos(psi), x[1] - p.b * math.sin(psi), psi, x[2],
                         x[3], f[3]])

    def sideslip(self) -> float:
        return math.atan2(self.x[10], self.x[3]) if self.x[3] > 0.1 else 0.0

    def yaw_rate(self) -> float:
        return self.x[5]


def controller_config(scenario: pathlib.Path, case: Case, scheme: str) -> Dict[str, Any]:
    """The scenario's configuration with the BMW's wheelbase, the exact Jacobian and the scheme."""
    with open(scenario, "rb") as fh:
        cfg = tomllib.load(fh)
    p = parameters_vehicle2()
    cfg.setdefault("vehicle", {})["wheelbase"] = p.a + p.b
    cfg.setdefault("feedback", {})["decouple_progress"] = False
    if case.told_rate:
        cfg["vehicle"]["max_steer_rate"] = case.rate
    cfg.setdefault("controller", {})["scheme"] = scheme
    return cfg


def run(manoeuvre: str, case: Case, scheme: str, duration: Optional[float] = None,
        seed: int = 1) -> Result:
    """One closed loop; `duration` [s] cuts the scenario's run short; `seed` of the noise."""
    scenario = MANOEUVRES[manoeuvre]
    cfg = controller_config(scenario, case, scheme)
    sc = mptrack.load_scenario(scenario)
    ctl = mptrack.Controller(cfg, previous_inputs=sc["previous_inputs"])
    ref = sc["reference"]
    ctl.set_reference(ref)
    car = MultiBodyCar(sc["initial_state"], cfg, case)
    noise = cfg.get("plant", {}).get("noise", {})
    std = np.array([noise.get(k, d) for k, d in [("s_std", 0.0), ("y_std", 0.0),
                                                 ("theta_std", 0.0), ("delta_std", 0.002),
                                                 ("v_std", 0.0), ("alpha_std", 0.1)]])
    rng = np.random.default_rng(seed)
    dt, t0 = ctl.dt, sc["t0"]
    n = math.floor((duration or sc["duration"]) / dt + 1e-9)
    e2, e_max, beta_max, r_max, d_max, ay_max, resets, sat = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0
    spun, t_spin, steps = False, None, 0
    trace: List[Tuple[float, float, float, float]] = []
    for k in range(n):
        t = t0 + k * dt
        x = car.state()
        r = np.array([np.interp(t, ref[:, 0], ref[:, j]) for j in (1, 2, 3)])
        st, ct = math.sin(r[2]), math.cos(r[2])
        e_lat = -st * (x[0] - r[0]) + ct * (x[1] - r[1])
        e_head = math.atan2(math.sin(x[2] - r[2]), math.cos(x[2] - r[2]))
        e2 += e_lat * e_lat
        e_max = max(e_max, abs(e_lat))
        beta_max = max(beta_max, abs(car.sideslip()))
        r_max = max(r_max, abs(car.yaw_rate()))
        d_max = max(d_max, abs(x[3]))
        ay_max = max(ay_max, abs(car.a_y))
        steps += 1
        trace.append((t, e_lat, car.sideslip(), x[3]))
        if abs(car.sideslip()) > SPIN_SIDESLIP or abs(e_head) > SPIN_HEADING:
            spun, t_spin = True, t
            break
        out = ctl.step(t, x + std * rng.standard_normal(6))
        resets += bool(out.reset)
        sat += bool(out.saturated)
        try:
            car.advance(out.command, dt)
        except ZeroDivisionError:  # a wheel stopped: the MB model has left its domain
            spun, t_spin = True, t
            break
    return Result(manoeuvre, case.name, scheme, math.sqrt(e2 / steps), e_max, spun, t_spin,
                  beta_max, r_max, d_max, ay_max, resets, sat, t0 + steps * dt, trace)


#: Sampling of `lateral_limit`'s ramp [steps of H]: 0.25 s.
LIMIT_SAMPLE = 250


def lateral_limit(v: float, steer_rate: float = 0.005, t_end: float = 40.0,
                  suspension: float = 1.0) -> Tuple[float, float]:
    """The BMW's largest steady lateral acceleration at speed `v` [m/s]: a slow steering
    ramp (`steer_rate` [rad/s], quasi-steady) with the speed held by a proportional
    acceleration command. Returns the lateral acceleration of the sprung mass [m/s^2] and
    the steering angle [rad] where the car's steady-state gain d a_y / d delta has doubled
    from its linear value: beyond it the yaw diverges (the car spins and rolls). Without
    such a point, the largest sample before the car spins.
    `suspension` scales the springs and dampers as the case of that name does."""
    p = parameters_vehicle2()
    for k in ("K_sf", "K_sr", "K_sdf", "K_sdr"):
        setattr(p, k, getattr(p, k) * suspension)
    x = init_mb([0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0], p)
    best, at = 0.0, 0.0
    samples: List[Tuple[float, float]] = []  # (delta, a_y) every SAMPLE steps
    for i in range(round(t_end / H)):
        u = [steer_rate, 2.0 * (v - x[3])]
        try:
            k1 = vehicle_dynamics_mb(x, u, p)
            k2 = vehicle_dynamics_mb([a + 0.5 * H * b for a, b in zip(x, k1)], u, p)
            k3 = vehicle_dynamics_mb([a + 0.5 * H * b for a, b in zip(x, k2)], u, p)
            k4 = vehicle_dynamics_mb([a + H * b for a, b in zip(x, k3)], u, p)
        except ZeroDivisionError:  # a wheel stopped: past the limit
            break
        x = [a + H / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        # The sprung mass's lateral acceleration, v_y' + r v_x (bounded by the tyres).
        a_y = k1[10] + x[5] * x[3]
        if i % LIMIT_SAMPLE:
            continue
        samples.append((x[2], a_y))
        # The linear range's gain d a_y / d delta from the samples at 0.01-0.03 rad; the
        # limit is where the local gain has grown to twice it (the yaw diverges).
        lin = [(d, a) for d, a in samples if 0.01 <= d <= 0.03]
        if len(samples) >= 2 and len(lin) >= 2 and samples[-1][0] > 0.03:
            gain0 = (lin[-1][1] - lin[0][1]) / (lin[-1][0] - lin[0][0])
            (d0, a0), (d1, a1) = samples[-2], samples[-1]
            if (a1 - a0) / (d1 - d0) > 2.0 * gain0:
                return a0, d0
        if a_y > best:
            best, at = a_y, x[2]
    return best, at


def _job(args: Tuple[str, Case, str]) -> Result:
    return run(*args)


COLUMNS = ["manoeuvre", "case", "scheme", "plant_rate", "dead_time", "lag_factor", "told_rate",
           "rms_lat", "max_lat", "spun", "t_spin", "max_sideslip", "max_yaw_rate", "max_steer",
           "max_ay", "resets", "saturated", "t_end"]


def write(results: List[Result], out: pathlib.Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    cases = {c.name: c for c in CASES}
    with open(out / "multibody.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in results:
            c = cases[r.case]
            w.writerow([r.manoeuvre, r.case, r.scheme, c.rate, c.delay, c.lag_factor,
                        int(c.told_rate), f"{r.rms_lat:.4f}", f"{r.max_lat:.4f}", int(r.spun),
                        "" if r.t_spin is None else f"{r.t_spin:.2f}", f"{r.max_sideslip:.4f}",
                        f"{r.max_yaw_rate:.4f}", f"{r.max_steer:.4f}", f"{r.max_ay:.2f}", r.resets, r.saturated,
                        f"{r.t_end:.2f}"])
    by = {(r.manoeuvre, r.case, r.scheme): r for r in results}

    def cell(r: Result) -> str:
        if r.t_spin is not None:
            return f"**spun at {r.t_spin:.2f} s** ({r.rms_lat:.3f} / {r.max_lat:.2f} before)"
        return f"{r.rms_lat:.4f} / {r.max_lat:.3f}"

    lines = [
        "Closed loop against CommonRoad's multi-body BMW 320i (`scripts/multibody.py`):",
        "lateral RMS / max of the rear axle to the reference [m], or the time the car spun",
        f"(|sideslip| > {SPIN_SIDESLIP} rad or heading error > 90 deg); max |sideslip| [deg];",
        "resets of the full scheme.",
        "",
        "| manoeuvre | case | full scheme | pure pursuit | max sideslip full / pp [deg] | resets |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for m in MANOEUVRES:
        for c in CASES:
            f, pp = by.get((m, c.name, "full")), by.get((m, c.name, "pure_pursuit"))
            if f is None or pp is None:
                continue
            lines.append(f"| {m} | {c.name} | {cell(f)} | {cell(pp)} | "
                         f"{math.degrees(f.max_sideslip):.1f} / {math.degrees(pp.max_sideslip):.1f}"
                         f" | {f.resets} |")
    (out / "multibody.md").write_text("\n".join(lines) + "\n")
    plot(by, out / "multibody.svg")


#: The runs of the plot: (case, scheme, label).
PLOTTED = [("nominal", "full", "full scheme, nominal"),
           ("nominal", "pure_pursuit", "pure pursuit, nominal"),
           ("suspension x 3", "full", "full scheme, suspension x 3"),
           ("lag x 0.7", "full", "full scheme, lag x 0.7")]


def plot(by: Dict[Tuple[str, str, str], Result], path: pathlib.Path) -> None:
    """ISO 3888-1 on the BMW: lateral error, sideslip and steering against time."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        matplotlib.rcParams["svg.hashsalt"] = "multibody"  # the same file from the same runs
        import matplotlib.pyplot as plt
    except ImportError:
        return
    runs = [(by[("iso3888_1", c, s)], label) for c, s, label in PLOTTED
            if ("iso3888_1", c, s) in by]
    if not runs:
        return
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for r, label in runs:
        tr = np.array(r.trace)
        tag = label if r.t_spin is None else f"{label} (spun at {r.t_spin:.2f} s)"
        axes[0].plot(tr[:, 0], tr[:, 1], label=tag)
        axes[1].plot(tr[:, 0], np.degrees(tr[:, 2]))
        axes[2].plot(tr[:, 0], tr[:, 3])
    axes[0].set_ylabel("lateral error [m]")
    axes[1].set_ylabel("sideslip of the CG [deg]")
    axes[2].set_ylabel("steering angle [rad]")
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("ISO 3888-1 at 60 km/h on CommonRoad's multi-body BMW 320i")
    axes[0].legend(fontsize=8)
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, metadata={"Date": None})
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "multibody")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--manoeuvre", action="append", choices=list(MANOEUVRES))
    ap.add_argument("--case", action="append", choices=[c.name for c in CASES])
    ap.add_argument("--duration", type=float, help="cut each run to this many seconds")
    ap.add_argument("--limit", type=float, metavar="V",
                    help="only print the BMW's largest steady lateral acceleration at V m/s")
    a = ap.parse_args()
    if a.limit is not None:
        ay, delta = lateral_limit(a.limit)
        print(f"v = {a.limit} m/s: largest steady lateral acceleration {ay:.2f} m/s^2 "
              f"at a steering angle of {delta:.4f} rad")
        return 0
    jobs = [(m, c, s) for m in (a.manoeuvre or MANOEUVRES) for c in CASES
            if not a.case or c.name in a.case for s in SCHEMES]
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        results = list(ex.map(_job, jobs) if a.duration is None
                       else ex.map(run, *zip(*jobs), [a.duration] * len(jobs)))
    for r in results:
        held = "held" if r.t_spin is None else f"SPUN at {r.t_spin:.2f}"
        print(f"{r.manoeuvre:11s} {r.case:22s} {r.scheme:12s} rms {r.rms_lat:.4f} max "
              f"{r.max_lat:.3f} {held} "
              f"beta {math.degrees(r.max_sideslip):.1f} deg resets {r.resets}", flush=True)
    write(results, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
