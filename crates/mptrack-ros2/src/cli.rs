//! The command line: `--config FILE` (the controller's TOML sections, as the C API reads
//! them), the DDS settings, the node's name and the topic remapping. Also the ROS 2 launch
//! convention `--ros-args -r FROM:=TO -r __node:=NAME -r __ns:=NS`, so that a launch file's
//! `remappings` work unchanged.

use std::path::PathBuf;

use clap::Parser;
use mptrack::control::ControllerConfig;

use crate::follower::{Follower, Timeouts};
use crate::node::NodeSettings;

/// The topics, by their key in `--remap KEY:=NAME`.
#[derive(Debug, Clone, PartialEq)]
pub struct Topics {
    /// `trajectory`: autoware_planning_msgs/Trajectory in.
    pub trajectory: String,
    /// `odometry`: nav_msgs/Odometry in.
    pub odometry: String,
    /// `steering`: autoware_vehicle_msgs/SteeringReport in.
    pub steering: String,
    /// `acceleration`: geometry_msgs/AccelWithCovarianceStamped in.
    pub acceleration: String,
    /// `control_cmd`: autoware_control_msgs/Control out.
    pub control_cmd: String,
    /// `predicted_trajectory`: autoware_planning_msgs/Trajectory out.
    pub predicted_trajectory: String,
    /// `diagnostic`: diagnostic_msgs/DiagnosticStatus out.
    pub diagnostic: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            trajectory: "/planning/scenario_planning/trajectory".into(),
            odometry: "/localization/kinematic_state".into(),
            steering: "/vehicle/status/steering_status".into(),
            acceleration: "/localization/acceleration".into(),
            control_cmd: "/control/trajectory_follower/control_cmd".into(),
            predicted_trajectory: "/control/trajectory_follower/lateral/predicted_trajectory"
                .into(),
            diagnostic: "/control/trajectory_follower/mptrack/status".into(),
        }
    }
}

impl Topics {
    /// The keys, in field order.
    pub const KEYS: [&'static str; 7] = [
        "trajectory",
        "odometry",
        "steering",
        "acceleration",
        "control_cmd",
        "predicted_trajectory",
        "diagnostic",
    ];

    fn slots(&mut self) -> [&mut String; 7] {
        [
            &mut self.trajectory,
            &mut self.odometry,
            &mut self.steering,
            &mut self.acceleration,
            &mut self.control_cmd,
            &mut self.predicted_trajectory,
            &mut self.diagnostic,
        ]
    }

    /// Applies `FROM:=TO`; `FROM` is a key or the topic's current name.
    pub fn remap(&mut self, rule: &str) -> Result<(), String> {
        let Some((from, to)) = rule.split_once(":=") else {
            return Err(format!("--remap {rule:?}: expected FROM:=TO"));
        };
        if to.is_empty() || !to.starts_with('/') {
            return Err(format!(
                "--remap {rule:?}: the new name must be an absolute topic name (/...)"
            ));
        }
        for (key, slot) in Self::KEYS.iter().zip(self.slots()) {
            if from == *key || from == slot.as_str() {
                *slot = to.to_string();
                return Ok(());
            }
        }
        Err(format!(
            "--remap {rule:?}: {from:?} is none of the node's topics (keys: {}, or a topic's name)",
            Self::KEYS.join(", ")
        ))
    }
}

/// mptrack-ros2: the mptrack controller as Autoware's trajectory follower (docs/ros2.md).
// The field docs are also the `--help` text, where `[s]` and `[vehicle]` are read as written;
// rustdoc would take them for links.
#[allow(rustdoc::broken_intra_doc_links)]
#[derive(Debug, Parser)]
#[command(name = "mptrack-ros2", version, about)]
pub struct Args {
    /// The controller's TOML sections ([vehicle], [optimizer], [feedback], [controller],
    /// [filter]; a scenario file works). Default: the paper's settings.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// DDS domain id (ROS_DOMAIN_ID; ros2-client does not read it). Default: ROS_DOMAIN_ID
    /// if set, else 0.
    #[arg(long, value_name = "N")]
    pub domain_id: Option<u16>,
    /// Use and announce only the loopback interface (ROS_LOCALHOST_ONLY=1).
    #[arg(long)]
    pub localhost_only: bool,
    /// Node name.
    #[arg(long, default_value = "controller_node_exe")]
    pub node_name: String,
    /// Node namespace.
    #[arg(long, default_value = "/control/trajectory_follower")]
    pub namespace: String,
    /// FROM:=TO: FROM is a topic's key (trajectory, odometry, steering, acceleration,
    /// control_cmd, predicted_trajectory, diagnostic) or its default name. Repeatable.
    #[arg(long, short = 'r', value_name = "FROM:=TO")]
    pub remap: Vec<String>,
    /// Odometry, steering or acceleration older than this is stale [s].
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub timeout: f64,
    /// A trajectory older than this is stale [s] (default: never; Autoware's planner
    /// republishes at 10 Hz, a test may publish once).
    #[arg(long, value_name = "S")]
    pub trajectory_timeout: Option<f64>,
    /// frame_id of the predicted trajectory.
    #[arg(long, default_value = "map")]
    pub frame_id: String,
    /// Exit after this long [s] (measurements); default: run until killed.
    #[arg(long, value_name = "S")]
    pub run_for: Option<f64>,
    /// Test mode: echo every message type on /mptrack_echo/in/TYPE to
    /// /mptrack_echo/out/TYPE instead of controlling (the round-trip tests).
    #[arg(long)]
    pub echo: bool,
}

/// Command-line arguments with a `--ros-args` tail turned into ours (`-r`/`--remap
/// FROM:=TO`, `__node:=`, `__ns:=`); other ROS arguments are an error naming them.
pub fn normalize(args: Vec<String>) -> Result<Vec<String>, String> {
    let mut out = Vec::with_capacity(args.len());
    let mut ros = false;
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        if a == "--ros-args" {
            ros = true;
            continue;
        }
        if a == "--" && ros {
            ros = false;
            continue;
        }
        if !ros {
            out.push(a);
            continue;
        }
        match a.as_str() {
            "-r" | "--remap" => {
                let rule = it
                    .next()
                    .ok_or_else(|| format!("--ros-args {a}: expected FROM:=TO"))?;
                if let Some(name) = rule.strip_prefix("__node:=") {
                    out.extend(["--node-name".to_string(), name.to_string()]);
                } else if let Some(ns) = rule.strip_prefix("__ns:=") {
                    out.extend(["--namespace".to_string(), ns.to_string()]);
                } else {
                    out.extend(["--remap".to_string(), rule]);
                }
            }
            other => {
                return Err(format!(
                    "--ros-args {other}: not supported (only -r/--remap FROM:=TO, __node:=, \
                     __ns:=); the controller's settings come from --config FILE"
                ));
            }
        }
    }
    Ok(out)
}

/// The controller's configuration from `--config`, with the file, field and line of an
/// error.
pub fn load_config(path: Option<&PathBuf>) -> Result<ControllerConfig, String> {
    let Some(path) = path else {
        return Ok(ControllerConfig::default());
    };
    let shown = path.display();
    let bytes = std::fs::read(path).map_err(|e| format!("--config {shown}: cannot read: {e}"))?;
    let config = mptrack_c::config::controller_config(&bytes).map_err(|e| {
        if e.line > 0 {
            format!("{shown}:{}: {}", e.line, e.message)
        } else {
            format!("{shown}: {}", e.message)
        }
    })?;
    if !Follower::scheme_supported(config.controller.scheme) {
        return Err(format!(
            "{shown}: controller.scheme: \"{}\": the node runs \"full\", \"feedforward\" or \
             \"feedback\" (the baselines run in the simulator)",
            config.controller.scheme.as_str()
        ));
    }
    Ok(config)
}

/// Everything the node needs from the arguments.
pub fn settings(args: &Args) -> Result<(NodeSettings, ControllerConfig, Timeouts), String> {
    let config = load_config(args.config.as_ref())?;
    let mut topics = Topics::default();
    for rule in &args.remap {
        topics.remap(rule)?;
    }
    let domain_id = match args.domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => v.trim().parse::<u16>().map_err(|_| {
                format!("ROS_DOMAIN_ID={v:?}: not a domain id (0-232); or pass --domain-id")
            })?,
            _ => 0,
        },
    };
    if domain_id > 232 {
        return Err(format!("--domain-id {domain_id}: must be in 0..=232"));
    }
    let positive = |name: &str, v: f64| {
        if v > 0.0 && !v.is_nan() {
            Ok(v)
        } else {
            Err(format!("{name} {v}: must be a positive number of seconds"))
        }
    };
    let timeouts = Timeouts {
        measurement: positive("--timeout", args.timeout)?,
        trajectory: match args.trajectory_timeout {
            Some(v) => positive("--trajectory-timeout", v)?,
            None => f64::INFINITY,
        },
    };
    if let Some(v) = args.run_for {
        positive("--run-for", v)?;
    }
    let localhost_only = args.localhost_only
        || std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1")
        || std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").is_ok_and(|v| v.trim() == "LOCALHOST");
    Ok((
        NodeSettings {
            domain_id,
            localhost_only,
            name: args.node_name.clone(),
            namespace: args.namespace.clone(),
            topics,
            frame_id: args.frame_id.clone(),
            run_for: args.run_for,
        },
        config,
        timeouts,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remap_by_key_or_name() {
        let mut t = Topics::default();
        t.remap("odometry:=/sim/odom").unwrap();
        t.remap("/control/trajectory_follower/control_cmd:=/x/cmd")
            .unwrap();
        assert_eq!(t.odometry, "/sim/odom");
        assert_eq!(t.control_cmd, "/x/cmd");
        assert!(t.remap("odometry=/a").unwrap_err().contains("FROM:=TO"));
        assert!(t.remap("nope:=/a").unwrap_err().contains("\"nope\""));
        assert!(
            t.remap("steering:=relative")
                .unwrap_err()
                .contains("absolute")
        );
    }

    #[test]
    fn ros_args_become_ours() {
        let a = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let out = normalize(a(&[
            "x",
            "--config",
            "c.toml",
            "--ros-args",
            "-r",
            "__node:=ctl",
            "-r",
            "__ns:=/c",
            "--remap",
            "odometry:=/o",
        ]))
        .unwrap();
        assert_eq!(
            out,
            a(&[
                "x",
                "--config",
                "c.toml",
                "--node-name",
                "ctl",
                "--namespace",
                "/c",
                "--remap",
                "odometry:=/o"
            ])
        );
        let e = normalize(a(&["x", "--ros-args", "-p", "a:=1"])).unwrap_err();
        assert!(e.contains("-p"), "{e}");
    }

    #[test]
    fn config_errors_name_file_field_and_line() {
        let dir = std::env::temp_dir().join(format!("mptrack-ros2-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.toml");
        std::fs::write(&p, "[feedback]\ndt = -1.0\n").unwrap();
        let e = load_config(Some(&p)).unwrap_err();
        assert!(
            e.contains("bad.toml:2:") && e.contains("feedback.dt"),
            "{e}"
        );
        std::fs::write(&p, "[controller]\nscheme = \"stanley\"\n").unwrap();
        let e = load_config(Some(&p)).unwrap_err();
        assert!(e.contains("controller.scheme"), "{e}");
        let e = load_config(Some(&dir.join("missing.toml"))).unwrap_err();
        assert!(
            e.contains("missing.toml") && e.contains("cannot read"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
