//! Vehicles and solutions: the CommonRoad vehicle types ([`CrVehicle`]), the executed
//! trajectory on the scenario's time grid at the centre of gravity ([`solution_states`]) and
//! the solution XML ([`solution_xml`]).

use mptrack::model::idx;

use super::read::Document;
use super::{Result, whole_file};
use crate::scenario::Scenario;
use crate::sim::LogRow;

impl Document {
    /// The solution parameters for a run of the planning problem.
    pub fn solution_spec(
        &self,
        model: CrModel,
        vehicle: &CrVehicle,
        plant_wheelbase: f64,
    ) -> SolutionSpec {
        SolutionSpec {
            scenario_id: self.benchmark_id.clone(),
            planning_problem_id: self.planning_problem.id,
            dt: self.dt,
            initial_time_step: self.planning_problem.initial.time_step,
            model,
            vehicle: *vehicle,
            plant_wheelbase,
        }
    }

    /// The CommonRoad solution XML of a run of `scenario` (mapped from this document) with
    /// the log `log` (world-frame plant states).
    pub fn solution_xml(
        &self,
        scenario: &Scenario,
        log: &[LogRow],
        model: CrModel,
        vehicle: &CrVehicle,
    ) -> Result<String> {
        let spec = self.solution_spec(model, vehicle, scenario.plant.wheelbase);
        let samples = world_samples(log);
        let mut states = solution_states(&samples, &spec);
        let Some(first) = states.first() else {
            return Err(whole_file(
                "the run's log is empty or not increasing in time: no solution",
            ));
        };
        // The plant's heading is continuous from the road's direction, which may differ
        // from the planning problem's initial orientation by whole turns (found on
        // ITA_Foggia-6_1: 3.308 against -2.975 rad); CommonRoad's checker compares the first
        // state's orientation as a number, so every state is shifted by those turns.
        let turns = ((self.planning_problem.initial.orientation - first.orientation)
            / std::f64::consts::TAU)
            .round();
        if turns != 0.0 {
            for st in &mut states {
                st.orientation += turns * std::f64::consts::TAU;
            }
        }
        Ok(solution_xml(&states, &spec))
    }
}

/// The plant's states of a log as world samples (the closed loop runs in world coordinates:
/// `s, y, theta` of the plant are `x, y, psi`), times from the first row.
pub fn world_samples(log: &[LogRow]) -> Vec<WorldSample> {
    let t0 = log.first().map_or(0.0, |r| r.t);
    log.iter()
        .map(|r| WorldSample {
            t: r.t - t0,
            x: r.plant[idx::S],
            y: r.plant[idx::Y],
            psi: r.plant[idx::THETA],
            v: r.plant[idx::V],
            delta: r.plant[idx::DELTA],
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Vehicles and solutions
// ---------------------------------------------------------------------------------------

/// A CommonRoad vehicle type: the parameters of commonroad-vehicle-models
/// (`parameters_vehicle<id>`) that mptrack uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrVehicle {
    /// The vehicle type id of CommonRoad's vehicle ids (`KS2`: 2).
    pub id: u8,
    /// The car the parameters come from.
    pub name: &'static str,
    /// Length `l` (m).
    pub length: f64,
    /// Width `w` (m).
    pub width: f64,
    /// Distance `a` from the centre of gravity to the front axle (m).
    pub a: f64,
    /// Distance `b` = `l_r` from the centre of gravity to the rear axle (m).
    pub b: f64,
    /// Largest steering angle (rad).
    pub max_steer: f64,
    /// Largest steering rate (rad/s).
    pub max_steer_rate: f64,
    /// Largest speed (m/s).
    pub max_speed: f64,
}

impl CrVehicle {
    /// The wheelbase `a + b` (m).
    pub fn wheelbase(&self) -> f64 {
        self.a + self.b
    }

    /// The vehicle of type `id` (1, 2 or 3).
    pub fn by_id(id: u8) -> Option<&'static CrVehicle> {
        VEHICLES.iter().find(|v| v.id == id)
    }
}

/// CommonRoad's passenger cars, from commonroad-vehicle-models 3.0.2
/// (`parameters/parameters_vehicle{1,2,3}.yaml`). Type 4, the truck, is a trailer model (KST)
/// and is not offered.
pub const VEHICLES: [CrVehicle; 3] = [
    CrVehicle {
        id: 1,
        name: "Ford Escort",
        length: 4.298,
        width: 1.674,
        a: 0.88392,
        b: 1.50876,
        max_steer: 0.91,
        max_steer_rate: 0.4,
        max_speed: 45.8,
    },
    CrVehicle {
        id: 2,
        name: "BMW 320i",
        length: 4.508,
        width: 1.61,
        a: 1.1561957064,
        b: 1.4227170936,
        max_steer: 1.066,
        max_steer_rate: 0.4,
        max_speed: 50.8,
    },
    CrVehicle {
        id: 3,
        name: "VW Vanagon",
        length: 4.569,
        width: 1.844,
        a: 1.1507916024,
        b: 1.3211363976,
        max_steer: 1.023,
        max_steer_rate: 0.4,
        max_speed: 41.7,
    },
];

/// The default vehicle: the BMW 320i (type 2).
pub const DEFAULT_VEHICLE: CrVehicle = VEHICLES[1];

/// The vehicle model of a solution's trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CrModel {
    /// Kinematic single track (`ksState`: position, steering angle, velocity, orientation).
    #[default]
    Ks,
    /// Single track (`stState`: KS's fields and yaw rate and slip angle).
    St,
}

impl CrModel {
    /// `KS` or `ST`, as in a vehicle id.
    pub fn as_str(&self) -> &'static str {
        match self {
            CrModel::Ks => "KS",
            CrModel::St => "ST",
        }
    }
}

/// The cost function id of the solutions: `SM1`, CommonRoad's smoothness cost (in
/// commonroad-drivability-checker's evaluation: 50 acceleration + 50 steering angle + 50
/// steering rate + 50 orientation offset + 20 velocity offset + 1 path length), the closest
/// of the standard ids to what the trajectory optimizer minimises. Every id is valid for KS
/// and ST; the id names how a solution is scored, it changes nothing in the trajectory.
pub const COST_FUNCTION: &str = "SM1";

/// One sample of the executed trajectory in world coordinates, at the rear axle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldSample {
    /// Time since the planning problem's initial state (s).
    pub t: f64,
    /// Rear-axle position (m).
    pub x: f64,
    /// Rear-axle position (m).
    pub y: f64,
    /// Heading `psi` (rad), world frame, continuous (not wrapped).
    pub psi: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Front-wheel steering angle of mptrack's plant (rad).
    pub delta: f64,
}

/// A state of the solution, at the centre of gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolutionState {
    /// Time step (the planning problem's initial time step + k).
    pub time_step: i64,
    /// CoG position (m).
    pub x: f64,
    /// CoG position (m).
    pub y: f64,
    /// Steering angle of the CommonRoad vehicle (rad).
    pub steering_angle: f64,
    /// Speed (m/s).
    pub velocity: f64,
    /// Orientation (rad).
    pub orientation: f64,
    /// Yaw rate (rad/s) (ST).
    pub yaw_rate: f64,
    /// Slip angle at the CoG (rad) (ST).
    pub slip_angle: f64,
}

/// What a solution is for.
#[derive(Debug, Clone, PartialEq)]
pub struct SolutionSpec {
    /// The scenario's `benchmarkID`.
    pub scenario_id: String,
    /// The planning problem's id.
    pub planning_problem_id: i64,
    /// `timeStepSize` (s).
    pub dt: f64,
    /// The planning problem's initial time step.
    pub initial_time_step: i64,
    /// The vehicle model of the states.
    pub model: CrModel,
    /// The vehicle.
    pub vehicle: CrVehicle,
    /// The wheelbase of the plant that produced the samples (m): the steering angle is
    /// converted to the CommonRoad vehicle's so that both turn on the same curvature.
    pub plant_wheelbase: f64,
}

/// Slack when counting time steps: `t_end / dt` is a ratio of decimal numbers whose rounding
/// must not drop the last step.
const STEP_SLACK: f64 = 1e-9;

/// The samples resampled on the scenario's time grid `t_k = k dt` (linear interpolation),
/// shifted from the rear axle to the centre of gravity, `k = 0 ..= floor(t_end / dt)`.
///
/// The steering angle is that of the CommonRoad vehicle on the same curvature,
/// `delta_cr = atan(L_cr / L tan delta)`; for ST the yaw rate and slip angle are the
/// kinematic ones, `psi' = v tan(delta_cr) / L_cr`, `beta = atan(l_r / L_cr tan delta_cr)`.
/// Samples must start at `t = 0` and increase in time; otherwise the result is empty.
pub fn solution_states(samples: &[WorldSample], spec: &SolutionSpec) -> Vec<SolutionState> {
    let Some(last) = samples.last() else {
        return Vec::new();
    };
    if samples[0].t.abs() > STEP_SLACK * spec.dt.max(1.0)
        || samples
            .windows(2)
            .any(|w| w[1].t.partial_cmp(&w[0].t) != Some(std::cmp::Ordering::Greater))
    {
        return Vec::new();
    }
    let steps = (last.t / spec.dt + STEP_SLACK).floor() as usize;
    let l_cr = spec.vehicle.wheelbase();
    let mut j = 0;
    (0..=steps)
        .map(|k| {
            let t = k as f64 * spec.dt;
            while j + 2 < samples.len() && samples[j + 1].t <= t {
                j += 1;
            }
            let (a, b) = if samples.len() == 1 {
                (samples[0], samples[0])
            } else {
                (samples[j], samples[j + 1])
            };
            let u = if b.t > a.t {
                ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let lerp = |p: f64, q: f64| p + u * (q - p);
            let psi = lerp(a.psi, b.psi);
            let v = lerp(a.v, b.v);
            let delta = lerp(a.delta, b.delta);
            let steering = (l_cr / spec.plant_wheelbase * delta.tan()).atan();
            let (sp, cp) = psi.sin_cos();
            SolutionState {
                time_step: spec.initial_time_step + k as i64,
                x: lerp(a.x, b.x) + spec.vehicle.b * cp,
                y: lerp(a.y, b.y) + spec.vehicle.b * sp,
                steering_angle: steering,
                velocity: v,
                orientation: psi,
                yaw_rate: v * steering.tan() / l_cr,
                slip_angle: (spec.vehicle.b / l_cr * steering.tan()).atan(),
            }
        })
        .collect()
}

/// The benchmark id of a solution: `<model><vehicle>:<cost>:<scenario id>:2020a`.
pub fn benchmark_id(spec: &SolutionSpec) -> String {
    format!(
        "{}{}:{COST_FUNCTION}:{}:2020a",
        spec.model.as_str(),
        spec.vehicle.id,
        spec.scenario_id
    )
}

/// The CommonRoad solution XML of the states (see docs/commonroad.md).
pub fn solution_xml(states: &[SolutionState], spec: &SolutionSpec) -> String {
    use std::fmt::Write;
    let (traj, st) = match spec.model {
        CrModel::Ks => ("ksTrajectory", "ksState"),
        CrModel::St => ("stTrajectory", "stState"),
    };
    let mut s = String::with_capacity(256 + states.len() * 320);
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="utf-8"?>"#);
    let _ = writeln!(
        s,
        r#"<CommonRoadSolution benchmark_id="{}">"#,
        xml_escape(&benchmark_id(spec))
    );
    let _ = writeln!(
        s,
        r#"  <{traj} planningProblem="{}">"#,
        spec.planning_problem_id
    );
    for x in states {
        let _ = writeln!(s, "    <{st}>");
        let mut field = |name: &str, v: f64| {
            let _ = writeln!(s, "      <{name}>{v:?}</{name}>");
        };
        field("x", x.x);
        field("y", x.y);
        field("steeringAngle", x.steering_angle);
        field("velocity", x.velocity);
        field("orientation", x.orientation);
        if spec.model == CrModel::St {
            field("yawRate", x.yaw_rate);
            field("slipAngle", x.slip_angle);
        }
        let _ = writeln!(s, "      <time>{}</time>", x.time_step);
        let _ = writeln!(s, "    </{st}>");
    }
    let _ = writeln!(s, "  </{traj}>");
    let _ = writeln!(s, "</CommonRoadSolution>");
    s
}

fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::super::read::{child, children, number, text};
    use super::*;

    fn spec(model: CrModel) -> SolutionSpec {
        SolutionSpec {
            scenario_id: "ZAM_Test-1_1_T-1".into(),
            planning_problem_id: 7,
            dt: 0.1,
            initial_time_step: 3,
            model,
            vehicle: DEFAULT_VEHICLE,
            plant_wheelbase: DEFAULT_VEHICLE.wheelbase(),
        }
    }

    /// Interpolating a straight, constant-speed drive is exact to rounding: the positions
    /// are a few hundred metres, so a few ulps of that.
    const GRID_TOL: f64 = 1e-9;

    #[test]
    fn solution_states_lie_on_the_grid_at_the_cog() {
        // A straight drive at 20 m/s along psi = 0.3, logged every 0.03 s (not a divisor
        // of the 0.1 s step) for 2.0 s.
        let psi: f64 = 0.3;
        let samples: Vec<WorldSample> = (0..=66)
            .map(|k| {
                let t = k as f64 * 0.03;
                WorldSample {
                    t,
                    x: 5.0 + 20.0 * t * psi.cos(),
                    y: -2.0 + 20.0 * t * psi.sin(),
                    psi,
                    v: 20.0,
                    delta: 0.0,
                }
            })
            .collect();
        let s = spec(CrModel::Ks);
        let states = solution_states(&samples, &s);
        // 1.98 s of log: steps 0..=19.
        assert_eq!(states.len(), 20);
        for (k, x) in states.iter().enumerate() {
            let t = k as f64 * 0.1;
            assert_eq!(x.time_step, 3 + k as i64);
            let (xr, yr) = (5.0 + 20.0 * t * psi.cos(), -2.0 + 20.0 * t * psi.sin());
            assert!((x.x - (xr + DEFAULT_VEHICLE.b * psi.cos())).abs() < GRID_TOL);
            assert!((x.y - (yr + DEFAULT_VEHICLE.b * psi.sin())).abs() < GRID_TOL);
            assert_eq!(
                (x.orientation, x.velocity, x.steering_angle),
                (psi, 20.0, 0.0)
            );
        }
        let xml = solution_xml(&states, &s);
        let doc = roxmltree::Document::parse(&xml).expect("well-formed");
        let root = doc.root_element();
        assert_eq!(
            root.attribute("benchmark_id"),
            Some("KS2:SM1:ZAM_Test-1_1_T-1:2020a")
        );
        let traj = child(root, "ksTrajectory").expect("ksTrajectory");
        assert_eq!(traj.attribute("planningProblem"), Some("7"));
        let first = child(traj, "ksState").unwrap();
        let names: Vec<&str> = first
            .children()
            .filter(|c| c.is_element())
            .map(|c| c.tag_name().name())
            .collect();
        assert_eq!(
            names,
            ["x", "y", "steeringAngle", "velocity", "orientation", "time"]
        );
        assert_eq!(text(child(first, "time").unwrap()), "3");
        // Numbers round-trip exactly.
        assert_eq!(number(child(first, "x").unwrap()).unwrap(), states[0].x);
        assert_eq!(children(traj, "ksState").count(), 20);
    }

    #[test]
    fn st_states_carry_the_kinematic_yaw_rate_and_slip() {
        // A plant of wheelbase 2.8 m on a circle of curvature kappa = tan(0.05) / 2.8.
        let l = 2.8;
        let delta: f64 = 0.05;
        let samples = [0.0, 0.1].map(|t| WorldSample {
            t,
            x: 0.0,
            y: 0.0,
            psi: 0.0,
            v: 10.0,
            delta,
        });
        let mut s = spec(CrModel::St);
        s.plant_wheelbase = l;
        let st = solution_states(&samples, &s);
        let kappa = delta.tan() / l;
        let l_cr = DEFAULT_VEHICLE.wheelbase();
        assert!((st[0].steering_angle.tan() / l_cr - kappa).abs() < GRID_TOL);
        assert!((st[0].yaw_rate - 10.0 * kappa).abs() < GRID_TOL);
        assert!((st[0].slip_angle.tan() - DEFAULT_VEHICLE.b * kappa).abs() < GRID_TOL);
        let xml = solution_xml(&st, &s);
        assert!(xml.contains("<stTrajectory planningProblem=\"7\">") && xml.contains("<yawRate>"));
        assert!(xml.contains("ST2:SM1:"));
        // Unordered samples give nothing rather than a wrong trajectory.
        assert!(solution_states(&[samples[1], samples[0]], &s).is_empty());
    }
}
