//! The follower: Autoware's inputs in, the controller's command out. No DDS here: the node
//! ([`crate::node`]) hands it messages and publishes what it returns, so that the mapping
//! and the input checks are tested without a network.
//!
//! # The mapping (docs/ros2.md has the table)
//! * Time: the controller's `t` \[s\] is ROS time less `epoch`, the whole seconds of the first
//!   trajectory's `header.stamp`: `t = (sec - epoch) + 1e-9 nanosec` (f64 keeps 1 ns over
//!   decades that way, not over the Unix epoch).
//! * Trajectory → reference rows: `t = t(header.stamp) + time_from_start`, `s, y` =
//!   `pose.position.x, y` (base_link, Autoware's rear-axle centre, is the model's point),
//!   `theta` = the yaw of `pose.orientation`, `delta` = `front_wheel_angle_rad`, `v` =
//!   `longitudinal_velocity_mps`, `alpha` = `acceleration_mps2`.
//! * Measured state `[s, y, theta, delta, v, alpha]`: odometry `pose.pose.position.x, y`,
//!   its yaw (kept continuous from step to step), the steering report's
//!   `steering_tire_angle`, odometry `twist.twist.linear.x`, and the acceleration's
//!   `accel.accel.linear.x`.
//! * Command: `lateral.steering_tire_angle = delta_in`, `steering_tire_rotation_rate =
//!   lambda_1 (delta_in - delta_est)` (the model's steering rate at this command, defined),
//!   `longitudinal.velocity` = the nominal's speed now, `acceleration = alpha_in` (defined),
//!   `jerk = lambda_2 (alpha_in - alpha_est)` (defined). All stamps are the odometry's stamp:
//!   the measurement time the command was computed for.
//!
//! # Memory
//! [`Follower::on_trajectory`] allocates (the reference). [`Follower::on_odometry`], the
//! control step, allocates nothing: it converts in place, runs
//! `FeedbackFeedforward::step`, builds the command on the stack and, after a planning step,
//! overwrites the predicted trajectory's points in place (tests/alloc.rs counts).

use std::time::Instant;

use mptrack::control::{
    Controller as _, ControllerConfig, FeedbackFeedforward, Scheme, StepOutput, StepStatus,
};
use mptrack::model::{NX, State};
use mptrack::reference::{MAX_ROWS, Reference};

use crate::msgs::{
    AccelWithCovarianceStamped, Control, Duration, Lateral, Longitudinal, Odometry, Pose,
    Quaternion, SteeringReport, Time, Trajectory, TrajectoryPoint,
};

/// The four inputs, in the order of [`Input::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// `/planning/scenario_planning/trajectory`.
    Trajectory,
    /// `/localization/kinematic_state`.
    Odometry,
    /// `/vehicle/status/steering_status`.
    Steering,
    /// `/localization/acceleration`.
    Acceleration,
}

impl Input {
    /// Every input.
    pub const ALL: [Input; 4] = [
        Input::Trajectory,
        Input::Odometry,
        Input::Steering,
        Input::Acceleration,
    ];

    /// Its name in statuses: `trajectory`, `odometry`, `steering`, `acceleration`.
    pub fn as_str(self) -> &'static str {
        match self {
            Input::Trajectory => "trajectory",
            Input::Odometry => "odometry",
            Input::Steering => "steering",
            Input::Acceleration => "acceleration",
        }
    }
}

/// How old an input may be (since it was received) before it is stale \[s\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timeouts {
    /// Odometry, steering and acceleration. Default 0.5 s (Autoware's `timeout_thr_sec`).
    pub measurement: f64,
    /// The trajectory; default `inf` (a trajectory stays valid until replaced, and the
    /// reference must cover the horizon anyway: `reference_too_short` says when not).
    pub trajectory: f64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            measurement: 0.5,
            trajectory: f64::INFINITY,
        }
    }
}

/// What one odometry message led to.
// The command variant is large (the step's report); boxing it would allocate in the control
// step, which allocates nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// An input has never arrived: nothing is published but the diagnostic.
    Waiting(Input),
    /// An input is older than its timeout (`age` \[s\]): nothing is published but the
    /// diagnostic.
    Stale {
        /// Which input.
        input: Input,
        /// Time since it was received \[s\].
        age: f64,
    },
    /// Faster than the feedback rate: this odometry is skipped (the next one steps).
    Skipped,
    /// The controller stepped: publish `command`; `planned` says whether the predicted
    /// trajectory was renewed.
    Command {
        /// The command.
        command: Control,
        /// The step's report.
        output: StepOutput,
        /// Whether [`Follower::predicted`] holds a new nominal.
        planned: bool,
    },
}

/// The node's state apart from DDS.
pub struct Follower {
    config: ControllerConfig,
    timeouts: Timeouts,
    controller: Option<FeedbackFeedforward>,
    /// Whole seconds of the first trajectory's stamp: the origin of the controller's time.
    epoch: Option<i32>,
    steering: Option<(SteeringReport, Instant)>,
    accel: Option<(AccelWithCovarianceStamped, Instant)>,
    trajectory_at: Option<Instant>,
    odometry_at: Option<Instant>,
    /// The last measured yaw (continuous) \[rad\].
    yaw: Option<f64>,
    /// `t` of the last step \[s\].
    last_t: Option<f64>,
    /// The nominal in world coordinates, on the optimizer's grid (preallocated).
    nominal: Vec<(f64, State)>,
    stride: usize,
    /// The predicted trajectory (points preallocated; overwritten after each plan).
    predicted: Trajectory,
}

/// Why a trajectory was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryError(pub String);

impl std::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Follower {
    /// A follower for the controller `config` (validated; the scheme must be the paper's
    /// `full`, `feedforward` or `feedback`), publishing the predicted trajectory in
    /// `frame_id`.
    pub fn new(config: ControllerConfig, timeouts: Timeouts, frame_id: &str) -> Self {
        Self {
            config,
            timeouts,
            controller: None,
            epoch: None,
            steering: None,
            accel: None,
            trajectory_at: None,
            odometry_at: None,
            yaw: None,
            last_t: None,
            nominal: Vec::new(),
            stride: 1,
            predicted: Trajectory {
                header: crate::msgs::Header {
                    stamp: Time::default(),
                    frame_id: frame_id.to_string(),
                },
                points: Vec::new(),
            },
        }
    }

    /// Whether `scheme` runs here (the baselines run in the simulator only).
    pub fn scheme_supported(scheme: Scheme) -> bool {
        scheme.layers().is_some()
    }

    /// The feedback interval `feedback.dt` \[s\].
    pub fn dt(&self) -> f64 {
        self.config.feedback.dt
    }

    /// The controller's time of a ROS time (see the module doc); `None` before the first
    /// trajectory.
    pub fn time_of(&self, stamp: Time) -> Option<f64> {
        self.epoch
            .map(|e| f64::from(stamp.sec - e) + f64::from(stamp.nanosec) * 1e-9)
    }

    /// A new trajectory: the reference from now on (the first one creates the controller).
    /// A refused trajectory changes nothing.
    pub fn on_trajectory(&mut self, msg: &Trajectory, now: Instant) -> Result<(), TrajectoryError> {
        if msg.points.len() < 2 {
            return Err(TrajectoryError(format!(
                "trajectory: {} points, at least 2 are needed",
                msg.points.len()
            )));
        }
        if msg.points.len() > MAX_ROWS {
            return Err(TrajectoryError(format!(
                "trajectory: {} points, at most {MAX_ROWS}",
                msg.points.len()
            )));
        }
        let epoch = self.epoch.unwrap_or(msg.header.stamp.sec);
        let t0 =
            f64::from(msg.header.stamp.sec - epoch) + f64::from(msg.header.stamp.nanosec) * 1e-9;
        let t = msg
            .points
            .iter()
            .map(|p| t0 + duration_s(p.time_from_start))
            .collect();
        let x = msg.points.iter().map(reference_state).collect();
        let reference =
            Reference::new(t, x).map_err(|e| TrajectoryError(format!("trajectory: {e}")))?;
        match &mut self.controller {
            Some(c) => c
                .set_reference(reference)
                .map_err(|e| TrajectoryError(format!("trajectory: {e}")))?,
            None => {
                let c = FeedbackFeedforward::new(&self.config, reference, &[])
                    .map_err(|e| TrajectoryError(format!("trajectory: {e}")))?;
                let dt_opt = c.optimizer().settings().dt;
                self.stride = ((dt_opt / c.dt()).round() as usize).max(1);
                let n = c.nominal_len().div_ceil(self.stride);
                self.nominal = vec![(0.0, State::zeros()); n];
                self.predicted.points = vec![TrajectoryPoint::default(); n];
                self.controller = Some(c);
                self.epoch = Some(epoch);
            }
        }
        self.trajectory_at = Some(now);
        Ok(())
    }

    /// A steering report.
    pub fn on_steering(&mut self, msg: SteeringReport, now: Instant) {
        self.steering = Some((msg, now));
    }

    /// An acceleration.
    pub fn on_acceleration(&mut self, msg: AccelWithCovarianceStamped, now: Instant) {
        self.accel = Some((msg, now));
    }

    /// The input that is missing or stale at `now`, if any, in the order of
    /// [`Input::ALL`].
    pub fn check_inputs(&self, now: Instant) -> Option<Outcome> {
        for input in Input::ALL {
            let (at, timeout) = match input {
                Input::Trajectory => (self.trajectory_at, self.timeouts.trajectory),
                Input::Odometry => (self.odometry_at, self.timeouts.measurement),
                Input::Steering => (self.steering.map(|s| s.1), self.timeouts.measurement),
                Input::Acceleration => {
                    (self.accel.as_ref().map(|a| a.1), self.timeouts.measurement)
                }
            };
            let Some(at) = at else {
                return Some(Outcome::Waiting(input));
            };
            let age = now.saturating_duration_since(at).as_secs_f64();
            if age > timeout {
                return Some(Outcome::Stale { input, age });
            }
        }
        None
    }

    /// An odometry message: the control step when every input is there and fresh.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn on_odometry(&mut self, msg: &Odometry, now: Instant) -> Outcome {
        self.odometry_at = Some(now);
        let raw_yaw = yaw(&msg.pose.pose.orientation);
        let yaw = match self.yaw {
            Some(prev) => continuous(raw_yaw, prev),
            None => raw_yaw,
        };
        self.yaw = Some(yaw);
        if let Some(o) = self.check_inputs(now) {
            return o;
        }
        let (Some(c), Some((steer, _)), Some((accel, _)), Some(epoch)) = (
            self.controller.as_mut(),
            self.steering.as_ref(),
            self.accel.as_ref(),
            self.epoch,
        ) else {
            return Outcome::Waiting(Input::Trajectory);
        };
        let stamp = msg.header.stamp;
        let t = f64::from(stamp.sec - epoch) + f64::from(stamp.nanosec) * 1e-9;
        let dt = c.dt();
        if let Some(last) = self.last_t
            && t >= last
            && t < last + 0.5 * dt
        {
            return Outcome::Skipped;
        }
        let p = &msg.pose.pose.position;
        let x = State::from([
            p.x,
            p.y,
            yaw,
            f64::from(steer.steering_tire_angle),
            msg.twist.twist.linear.x,
            accel.accel.accel.linear.x,
        ]);
        let output = c.step(t, &x);
        self.last_t = Some(t);
        let planned = output.solve.is_some() || output.status == StepStatus::ReferenceLoaded;
        if planned {
            let n = c.nominal_into(self.stride, &mut self.nominal);
            fill_predicted(&mut self.predicted, &self.nominal[..n], epoch, stamp);
        }
        let params = &self.config.vehicle;
        Outcome::Command {
            command: command(&output, stamp, params.steer_lag, params.accel_lag),
            output,
            planned,
        }
    }

    /// The predicted trajectory (the nominal on the optimizer's grid), renewed by each
    /// step that planned.
    pub fn predicted(&self) -> &Trajectory {
        &self.predicted
    }

    /// The controller's last optimizer error, as text.
    pub fn last_error(&self) -> Option<String> {
        self.controller
            .as_ref()
            .and_then(|c| c.last_error())
            .map(|e| e.to_string())
    }
}

/// A duration in seconds.
pub fn duration_s(d: Duration) -> f64 {
    f64::from(d.sec) + f64::from(d.nanosec) * 1e-9
}

/// The yaw of a unit quaternion \[rad\], in `(-pi, pi]`.
pub fn yaw(q: &Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// The quaternion of a yaw \[rad\] (about z).
pub fn quaternion(yaw: f64) -> Quaternion {
    let (s, c) = (0.5 * yaw).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// `yaw` moved by whole turns to within `pi` of `prev`; `yaw` itself, bit for bit, when it
/// is already (the usual case: no arithmetic touches the measurement).
pub fn continuous(yaw: f64, prev: f64) -> f64 {
    let d = yaw - prev;
    if d.abs() <= std::f64::consts::PI {
        return yaw;
    }
    yaw - (d / std::f64::consts::TAU).round() * std::f64::consts::TAU
}

/// The reference state of a trajectory point `[s, y, theta, delta, v, alpha]`.
fn reference_state(p: &TrajectoryPoint) -> State {
    let mut x = [0.0; NX];
    x[0] = p.pose.position.x;
    x[1] = p.pose.position.y;
    x[2] = yaw(&p.pose.orientation);
    x[3] = f64::from(p.front_wheel_angle_rad);
    x[4] = f64::from(p.longitudinal_velocity_mps);
    x[5] = f64::from(p.acceleration_mps2);
    State::from(x)
}

/// The predicted trajectory of the nominal `(t, x)`: stamped `stamp`, `time_from_start`
/// from it. Overwrites the preallocated points; allocates nothing.
fn fill_predicted(out: &mut Trajectory, nominal: &[(f64, State)], epoch: i32, stamp: Time) {
    out.header.stamp = stamp;
    let t0 = f64::from(stamp.sec - epoch) + f64::from(stamp.nanosec) * 1e-9;
    out.points.truncate(nominal.len());
    for (p, (t, x)) in out.points.iter_mut().zip(nominal) {
        let dt = (t - t0).max(0.0);
        let whole = dt.floor();
        *p = TrajectoryPoint {
            time_from_start: Duration {
                sec: whole as i32,
                nanosec: (((dt - whole) * 1e9).round() as u32).min(999_999_999),
            },
            pose: Pose {
                position: crate::msgs::Point {
                    x: x[0],
                    y: x[1],
                    z: 0.0,
                },
                orientation: quaternion(x[2]),
            },
            longitudinal_velocity_mps: x[4] as f32,
            lateral_velocity_mps: 0.0,
            acceleration_mps2: x[5] as f32,
            heading_rate_rps: 0.0,
            front_wheel_angle_rad: x[3] as f32,
            rear_wheel_angle_rad: 0.0,
        };
    }
}

/// The command of a step (see the module doc), stamped `stamp`.
pub fn command(o: &StepOutput, stamp: Time, steer_lag: f64, accel_lag: f64) -> Control {
    let delta_in = o.u_cmd[0];
    let alpha_in = o.u_cmd[1];
    Control {
        stamp,
        control_time: stamp,
        lateral: Lateral {
            stamp,
            control_time: stamp,
            steering_tire_angle: delta_in as f32,
            steering_tire_rotation_rate: (steer_lag * (delta_in - o.x_est[3])) as f32,
            is_defined_steering_tire_rotation_rate: true,
        },
        longitudinal: Longitudinal {
            stamp,
            control_time: stamp,
            velocity: o.x_nom[4] as f32,
            acceleration: alpha_in as f32,
            jerk: (accel_lag * (alpha_in - o.x_est[5])) as f32,
            is_defined_acceleration: true,
            is_defined_jerk: true,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Point};

    fn trajectory(stamp_sec: i32, y: f64) -> Trajectory {
        let points = (0..=100)
            .map(|k| TrajectoryPoint {
                time_from_start: Duration {
                    sec: k / 10,
                    nanosec: (k % 10) as u32 * 100_000_000,
                },
                pose: Pose {
                    position: Point {
                        x: k as f64,
                        y,
                        z: 0.0,
                    },
                    orientation: quaternion(0.0),
                },
                longitudinal_velocity_mps: 10.0,
                front_wheel_angle_rad: 0.0,
                ..TrajectoryPoint::default()
            })
            .collect();
        Trajectory {
            header: Header {
                stamp: Time {
                    sec: stamp_sec,
                    nanosec: 0,
                },
                frame_id: "map".into(),
            },
            points,
        }
    }

    fn odometry(sec: i32, nanosec: u32, x: f64) -> Odometry {
        let mut o = Odometry::default();
        o.header.stamp = Time { sec, nanosec };
        o.pose.pose.position.x = x;
        o.twist.twist.linear.x = 10.0;
        o
    }

    #[test]
    fn quaternion_and_yaw_agree_and_the_yaw_stays_continuous() {
        for a in [-3.1, -1.0, 0.0, 0.3, 3.1] {
            assert!((yaw(&quaternion(a)) - a).abs() < 1e-12, "{a}");
        }
        // Across +-pi the measured yaw keeps going; within pi it is the raw value exactly.
        assert_eq!(continuous(-3.1, 3.1), -3.1 + std::f64::consts::TAU);
        assert_eq!(continuous(0.123, 0.1), 0.123);
        assert_eq!(
            continuous(3.1, -3.1 + 4.0 * std::f64::consts::PI),
            3.1 + std::f64::consts::TAU
        );
    }

    #[test]
    fn nothing_until_every_input_then_commands() {
        let now = Instant::now();
        let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
        assert_eq!(
            f.on_odometry(&odometry(1000, 0, 0.0), now),
            Outcome::Waiting(Input::Trajectory)
        );
        f.on_trajectory(&trajectory(1000, 0.0), now).unwrap();
        f.on_steering(SteeringReport::default(), now);
        assert_eq!(
            f.on_odometry(&odometry(1000, 0, 0.0), now),
            Outcome::Waiting(Input::Acceleration)
        );
        f.on_acceleration(AccelWithCovarianceStamped::default(), now);
        let Outcome::Command {
            command, planned, ..
        } = f.on_odometry(&odometry(1000, 20_000_000, 0.2), now)
        else {
            panic!("no command");
        };
        assert!(planned, "the first step plans");
        assert_eq!(
            command.stamp,
            Time {
                sec: 1000,
                nanosec: 20_000_000
            }
        );
        assert!(command.lateral.is_defined_steering_tire_rotation_rate);
        assert!(command.longitudinal.is_defined_acceleration);
        // On the reference with zero error: straight ahead, the reference's speed.
        assert!(
            command.lateral.steering_tire_angle.abs() < 1e-6,
            "{command:?}"
        );
        assert!(
            (command.longitudinal.velocity - 10.0).abs() < 1e-3,
            "{command:?}"
        );
        let p = f.predicted();
        assert!(p.points.len() > 10 && p.header.frame_id == "map");
        // Faster than the feedback rate: skipped.
        assert_eq!(
            f.on_odometry(&odometry(1000, 25_000_000, 0.25), now),
            Outcome::Skipped
        );
    }

    #[test]
    fn a_stale_input_is_named_and_stops_the_commands() {
        let t0 = Instant::now();
        let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
        f.on_trajectory(&trajectory(1000, 0.0), t0).unwrap();
        f.on_steering(SteeringReport::default(), t0);
        f.on_acceleration(AccelWithCovarianceStamped::default(), t0);
        let later = t0 + std::time::Duration::from_millis(600);
        f.on_acceleration(AccelWithCovarianceStamped::default(), later);
        match f.on_odometry(&odometry(1000, 0, 0.0), later) {
            Outcome::Stale { input, age } => {
                assert_eq!(input, Input::Steering);
                assert!((age - 0.6).abs() < 1e-9, "{age}");
            }
            o => panic!("{o:?}"),
        }
    }

    #[test]
    fn a_bad_trajectory_is_refused_and_changes_nothing() {
        let now = Instant::now();
        let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
        let mut one = trajectory(1000, 0.0);
        one.points.truncate(1);
        assert!(
            f.on_trajectory(&one, now)
                .unwrap_err()
                .0
                .contains("at least 2")
        );
        let mut back = trajectory(1000, 0.0);
        back.points[5].time_from_start = Duration { sec: 0, nanosec: 0 };
        assert!(f.on_trajectory(&back, now).is_err());
        assert_eq!(
            f.on_odometry(&odometry(1000, 0, 0.0), now),
            Outcome::Waiting(Input::Trajectory)
        );
    }

    #[test]
    fn times_are_from_the_first_trajectory_s_whole_second() {
        let now = Instant::now();
        let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
        assert_eq!(f.time_of(Time { sec: 5, nanosec: 0 }), None);
        let mut tr = trajectory(1_700_000_000, 0.0);
        tr.header.stamp.nanosec = 250_000_000;
        f.on_trajectory(&tr, now).unwrap();
        assert_eq!(
            f.time_of(Time {
                sec: 1_700_000_002,
                nanosec: 500_000_000
            }),
            Some(2.5)
        );
    }
}
