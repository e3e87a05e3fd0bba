//! The messages the node exchanges, as plain structs in the field order of their ROS 2
//! definitions (CDR, the DDS wire format, is that order with no names). Each struct names
//! the message it mirrors; units are those of the definitions (SI, radians).
//!
//! Written by hand from the definitions of ROS 2 Kilted's `builtin_interfaces`,
//! `std_msgs`, `geometry_msgs`, `nav_msgs` and `diagnostic_msgs`, and of Autoware's
//! `autoware_planning_msgs`, `autoware_control_msgs` and `autoware_vehicle_msgs`
//! (autoware_msgs repository). `tests/ros2/msgs/` has Autoware's `.msg` files the tests
//! build rclpy's types from, so that both sides are checked against each other.

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch of the clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// `int32 sec` \[s\].
    pub sec: i32,
    /// `uint32 nanosec` \[ns\], in `[0, 1e9)`.
    pub nanosec: u32,
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// `int32 sec` \[s\].
    pub sec: i32,
    /// `uint32 nanosec` \[ns\], in `[0, 1e9)`.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `string frame_id`.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point` \[m\].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion` (unit; `w` last, as in the definition).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
    /// `float64 w` (default 1).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// `geometry_msgs/Point position` \[m\].
    pub position: Point,
    /// `geometry_msgs/Quaternion orientation`.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// `float64 x`.
    pub x: f64,
    /// `float64 y`.
    pub y: f64,
    /// `float64 z`.
    pub z: f64,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// `geometry_msgs/Vector3 linear` \[m/s\].
    pub linear: Vector3,
    /// `geometry_msgs/Vector3 angular` \[rad/s\].
    pub angular: Vector3,
}

/// `geometry_msgs/msg/Accel`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Accel {
    /// `geometry_msgs/Vector3 linear` \[m/s^2\].
    pub linear: Vector3,
    /// `geometry_msgs/Vector3 angular` \[rad/s^2\].
    pub angular: Vector3,
}

/// `float64[36] covariance`: a row-major 6×6 covariance (x, y, z, rotation about x, y,
/// z). serde derives arrays up to 32 entries only, so this one is (de)serialized by hand,
/// as a fixed-size tuple: CDR writes a fixed array as its elements, with no length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, slot) in c.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// `geometry_msgs/Pose pose`.
    pub pose: Pose,
    /// `float64[36] covariance`.
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// `geometry_msgs/Twist twist`.
    pub twist: Twist,
    /// `float64[36] covariance`.
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/AccelWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AccelWithCovariance {
    /// `geometry_msgs/Accel accel`.
    pub accel: Accel,
    /// `float64[36] covariance`.
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/AccelWithCovarianceStamped` (`/localization/acceleration`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AccelWithCovarianceStamped {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `geometry_msgs/AccelWithCovariance accel` (in `child` frame `base_link`).
    pub accel: AccelWithCovariance,
}

/// `nav_msgs/msg/Odometry` (`/localization/kinematic_state`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// `std_msgs/Header header` (the pose's frame, `map`).
    pub header: Header,
    /// `string child_frame_id` (the twist's frame, `base_link`).
    pub child_frame_id: String,
    /// `geometry_msgs/PoseWithCovariance pose`.
    pub pose: PoseWithCovariance,
    /// `geometry_msgs/TwistWithCovariance twist`.
    pub twist: TwistWithCovariance,
}

/// `autoware_planning_msgs/msg/TrajectoryPoint`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// `builtin_interfaces/Duration time_from_start` (from the trajectory's `header.stamp`).
    pub time_from_start: Duration,
    /// `geometry_msgs/Pose pose` (of `base_link`, the rear-axle centre).
    pub pose: Pose,
    /// `float32 longitudinal_velocity_mps` \[m/s\].
    pub longitudinal_velocity_mps: f32,
    /// `float32 lateral_velocity_mps` \[m/s\].
    pub lateral_velocity_mps: f32,
    /// `float32 acceleration_mps2` \[m/s^2\].
    pub acceleration_mps2: f32,
    /// `float32 heading_rate_rps` \[rad/s\].
    pub heading_rate_rps: f32,
    /// `float32 front_wheel_angle_rad` \[rad\].
    pub front_wheel_angle_rad: f32,
    /// `float32 rear_wheel_angle_rad` \[rad\].
    pub rear_wheel_angle_rad: f32,
}

/// `autoware_planning_msgs/msg/Trajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Trajectory {
    /// `std_msgs/Header header`.
    pub header: Header,
    /// `autoware_planning_msgs/TrajectoryPoint[] points`.
    pub points: Vec<TrajectoryPoint>,
}

/// `autoware_vehicle_msgs/msg/SteeringReport` (`/vehicle/status/steering_status`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SteeringReport {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `float32 steering_tire_angle` \[rad\].
    pub steering_tire_angle: f32,
}

/// `autoware_control_msgs/msg/Lateral`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Lateral {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `builtin_interfaces/Time control_time`.
    pub control_time: Time,
    /// `float32 steering_tire_angle` \[rad\], positive to the left.
    pub steering_tire_angle: f32,
    /// `float32 steering_tire_rotation_rate` \[rad/s\].
    pub steering_tire_rotation_rate: f32,
    /// `bool is_defined_steering_tire_rotation_rate`.
    pub is_defined_steering_tire_rotation_rate: bool,
}

/// `autoware_control_msgs/msg/Longitudinal`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Longitudinal {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `builtin_interfaces/Time control_time`.
    pub control_time: Time,
    /// `float32 velocity` \[m/s\].
    pub velocity: f32,
    /// `float32 acceleration` \[m/s^2\].
    pub acceleration: f32,
    /// `float32 jerk` \[m/s^3\].
    pub jerk: f32,
    /// `bool is_defined_acceleration`.
    pub is_defined_acceleration: bool,
    /// `bool is_defined_jerk`.
    pub is_defined_jerk: bool,
}

/// `autoware_control_msgs/msg/Control` (`/control/trajectory_follower/control_cmd`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Control {
    /// `builtin_interfaces/Time stamp`.
    pub stamp: Time,
    /// `builtin_interfaces/Time control_time`.
    pub control_time: Time,
    /// `autoware_control_msgs/Lateral lateral`.
    pub lateral: Lateral,
    /// `autoware_control_msgs/Longitudinal longitudinal`.
    pub longitudinal: Longitudinal,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    /// `string key`.
    pub key: String,
    /// `string value`.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// `byte level`: [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// `string name`.
    pub name: String,
    /// `string message`.
    pub message: String,
    /// `string hardware_id`.
    pub hardware_id: String,
    /// `diagnostic_msgs/KeyValue[] values`.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// `byte OK=0`.
    pub const OK: u8 = 0;
    /// `byte WARN=1`.
    pub const WARN: u8 = 1;
    /// `byte ERROR=2`.
    pub const ERROR: u8 = 2;
    /// `byte STALE=3`.
    pub const STALE: u8 = 3;
}

macro_rules! message {
    ($($t:ty),*) => { $(impl ros2_client::Message for $t {})* };
}
message!(
    Odometry,
    AccelWithCovarianceStamped,
    Trajectory,
    SteeringReport,
    Control,
    DiagnosticStatus
);

#[cfg(test)]
mod tests {
    use super::*;

    /// CDR (little endian, the encapsulation RustDDS and Fast DDS use) of a covariance is
    /// its 36 doubles and nothing else, and it reads back bit for bit.
    #[test]
    fn covariance_is_36_doubles_on_the_wire() {
        let mut c = [0.0; 36];
        for (i, v) in c.iter_mut().enumerate() {
            *v = i as f64 * 0.1 - 1.7;
        }
        let a = AccelWithCovariance {
            accel: Accel::default(),
            covariance: Covariance(c),
        };
        let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&a).unwrap();
        assert_eq!(bytes.len(), 6 * 8 + 36 * 8);
        let (back, _): (AccelWithCovariance, _) =
            cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes).unwrap();
        assert_eq!(back, a);
    }
}
