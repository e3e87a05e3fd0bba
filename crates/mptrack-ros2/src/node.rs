//! The ROS 2 side: the DDS participant, the node, its subscriptions and publications, and
//! the loop that hands messages to the [`Follower`].
//!
//! ros2-client reads neither `ROS_DOMAIN_ID` nor `ROS_LOCALHOST_ONLY` /
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`: the participant is built here from `--domain-id` and
//! `--localhost-only`. Its default subscription QoS is best-effort with depth 1, so every
//! QoS is spelled out: the subscriptions are Autoware's controller's `rclcpp::QoS{1}`
//! (reliable, volatile, keep last 1), the command is reliable, transient-local, depth 1.

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};

use crate::cli::Topics;
use crate::follower::{Follower, Outcome};
use crate::msgs::{
    AccelWithCovarianceStamped, Control, DiagnosticStatus, KeyValue, Odometry, SteeringReport,
    Trajectory,
};

/// Where the node lives on the ROS graph and how it reaches it.
#[derive(Debug, Clone)]
pub struct NodeSettings {
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// Only the loopback interface (127.0.0.1) is used and announced.
    pub localhost_only: bool,
    /// Node name (Autoware's: `controller_node_exe`).
    pub name: String,
    /// Node namespace (Autoware's: `/control/trajectory_follower`).
    pub namespace: String,
    /// Topic names.
    pub topics: Topics,
    /// The predicted trajectory's `frame_id`.
    pub frame_id: String,
    /// Stop after this long \[s\] (for measurements); `None` runs until killed.
    pub run_for: Option<f64>,
}

/// The QoS of Autoware's controller's subscriptions: `rclcpp::QoS{1}`.
fn input_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// The command's QoS: reliable, transient-local, depth 1 (a late subscriber gets the last
/// command).
fn command_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(5)))
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// The other publications: reliable, volatile, depth 1.
fn output_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(5)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

fn topic_name(name: &str) -> Result<Name, String> {
    Name::parse(name).map_err(|e| format!("topic {name:?}: not a ROS name ({e:?})"))
}

struct Io {
    trajectory: Subscription<Trajectory>,
    odometry: Subscription<Odometry>,
    steering: Subscription<SteeringReport>,
    accel: Subscription<AccelWithCovarianceStamped>,
    command: Publisher<Control>,
    predicted: Publisher<Trajectory>,
    diagnostic: Publisher<DiagnosticStatus>,
}

fn build(node: &mut Node, topics: &Topics) -> Result<Io, String> {
    let e = |what: &str| {
        let what = what.to_string();
        move |err: ros2_client::CreateError| format!("{what}: {err:?}")
    };
    let sub_topic = |name: &str, pkg: &str, ty: &str| {
        node.create_topic(
            &topic_name(name)?,
            MessageTypeName::new(pkg, ty),
            &input_qos(),
        )
        .map_err(e(name))
    };
    let t_traj = sub_topic(&topics.trajectory, "autoware_planning_msgs", "Trajectory")?;
    let t_odom = sub_topic(&topics.odometry, "nav_msgs", "Odometry")?;
    let t_steer = sub_topic(&topics.steering, "autoware_vehicle_msgs", "SteeringReport")?;
    let t_accel = sub_topic(
        &topics.acceleration,
        "geometry_msgs",
        "AccelWithCovarianceStamped",
    )?;
    let t_cmd = node
        .create_topic(
            &topic_name(&topics.control_cmd)?,
            MessageTypeName::new("autoware_control_msgs", "Control"),
            &command_qos(),
        )
        .map_err(e(&topics.control_cmd))?;
    let t_pred = node
        .create_topic(
            &topic_name(&topics.predicted_trajectory)?,
            MessageTypeName::new("autoware_planning_msgs", "Trajectory"),
            &output_qos(),
        )
        .map_err(e(&topics.predicted_trajectory))?;
    let t_diag = node
        .create_topic(
            &topic_name(&topics.diagnostic)?,
            MessageTypeName::new("diagnostic_msgs", "DiagnosticStatus"),
            &output_qos(),
        )
        .map_err(e(&topics.diagnostic))?;
    Ok(Io {
        trajectory: node
            .create_subscription(&t_traj, Some(input_qos()))
            .map_err(e(&topics.trajectory))?,
        odometry: node
            .create_subscription(&t_odom, Some(input_qos()))
            .map_err(e(&topics.odometry))?,
        steering: node
            .create_subscription(&t_steer, Some(input_qos()))
            .map_err(e(&topics.steering))?,
        accel: node
            .create_subscription(&t_accel, Some(input_qos()))
            .map_err(e(&topics.acceleration))?,
        command: node
            .create_publisher(&t_cmd, Some(command_qos()))
            .map_err(e(&topics.control_cmd))?,
        predicted: node
            .create_publisher(&t_pred, Some(output_qos()))
            .map_err(e(&topics.predicted_trajectory))?,
        diagnostic: node
            .create_publisher(&t_diag, Some(output_qos()))
            .map_err(e(&topics.diagnostic))?,
    })
}

/// The diagnostic of a status: level, name of the status, message, key values.
struct Report {
    level: u8,
    status: &'static str,
    message: String,
}

fn report(outcome: &Outcome, follower: &Follower) -> Option<Report> {
    Some(match outcome {
        Outcome::Waiting(input) => Report {
            level: DiagnosticStatus::WARN,
            status: "waiting_for_input",
            message: format!(
                "waiting_for_input: no {} yet; nothing is published",
                input.as_str()
            ),
        },
        Outcome::Stale { input, age } => Report {
            level: DiagnosticStatus::STALE,
            status: "stale_input",
            message: format!(
                "stale_input: {} last received {age:.3} s ago; no command is published",
                input.as_str()
            ),
        },
        Outcome::Skipped => return None,
        Outcome::Command { output, .. } => {
            let status = output.status.as_str();
            let level = if output.status.is_optimizer_failure() {
                DiagnosticStatus::ERROR
            } else if matches!(
                output.status,
                mptrack::control::StepStatus::MeasurementRejected
                    | mptrack::control::StepStatus::TimeWentBackwards { .. }
            ) {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            };
            let message = match (level, follower.last_error()) {
                (DiagnosticStatus::ERROR, Some(e)) => format!("{status}: {e}"),
                _ => status.to_string(),
            };
            Report {
                level,
                status,
                message,
            }
        }
    })
}

fn publish_report(io: &Io, r: &Report, node_fqn: &str) {
    let msg = DiagnosticStatus {
        level: r.level,
        name: format!("{node_fqn}: mptrack"),
        message: r.message.clone(),
        hardware_id: "mptrack-ros2".to_string(),
        values: vec![KeyValue {
            key: "status".to_string(),
            value: r.status.to_string(),
        }],
    };
    if let Err(e) = io.diagnostic.publish(msg) {
        eprintln!("mptrack-ros2: diagnostic not published: {e:?}");
    }
}

/// The ROS context on the DDS participant of `settings` (domain, localhost only): built
/// here, since ros2-client reads neither `ROS_DOMAIN_ID` nor the localhost setting.
fn context(settings: &NodeSettings) -> Result<Context, String> {
    let mut builder = DomainParticipantBuilder::new(settings.domain_id);
    if settings.localhost_only {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let participant = builder
        .build()
        .map_err(|e| format!("DDS participant (domain {}): {e:?}", settings.domain_id))?;
    Context::from_domain_participant(participant).map_err(|e| format!("ROS context: {e:?}"))
}

/// Runs the node until killed (or `run_for`).
pub fn run(settings: &NodeSettings, mut follower: Follower) -> Result<(), String> {
    let context = context(settings)?;
    let node_name = NodeName::new(&settings.namespace, &settings.name).map_err(|e| {
        format!(
            "--node-name {:?} / --namespace {:?}: not a ROS node name ({e:?})",
            settings.name, settings.namespace
        )
    })?;
    let node_fqn = node_name.fully_qualified_name();
    let mut node = context
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| format!("ROS node: {e:?}"))?;
    let io = build(&mut node, &settings.topics)?;

    // Edge-triggered (mio 1): every queue is drained after each wake-up. (RustDDS 0.15's
    // mio 0.6 channel is never drained by `take`: level-triggered it spins, edge-triggered
    // it stops waking after the first sample.)
    let mut poll = Poll::new().map_err(|e| format!("poll: {e}"))?;
    let mut io = io;
    let registry = poll.registry();
    let reg = |r: std::io::Result<()>| r.map_err(|e| format!("poll: {e}"));
    reg(registry.register(&mut io.trajectory, Token(0), Interest::READABLE))?;
    reg(registry.register(&mut io.odometry, Token(1), Interest::READABLE))?;
    reg(registry.register(&mut io.steering, Token(2), Interest::READABLE))?;
    reg(registry.register(&mut io.accel, Token(3), Interest::READABLE))?;
    let mut events = Events::with_capacity(16);

    let started = Instant::now();
    let tick = Duration::from_secs_f64(follower.dt());
    let mut next_check = started;
    let mut last_report: Option<(u8, &'static str)> = None;
    let mut last_report_at = started;
    eprintln!(
        "mptrack-ros2: {node_fqn} on domain {}{}; waiting for {}, {}, {}, {}",
        settings.domain_id,
        if settings.localhost_only {
            " (localhost only)"
        } else {
            ""
        },
        settings.topics.trajectory,
        settings.topics.odometry,
        settings.topics.steering,
        settings.topics.acceleration
    );
    loop {
        if let Some(limit) = settings.run_for
            && started.elapsed().as_secs_f64() > limit
        {
            return Ok(());
        }
        let timeout = next_check.saturating_duration_since(Instant::now());
        poll.poll(&mut events, Some(timeout.max(Duration::from_millis(1))))
            .map_err(|e| format!("poll: {e}"))?;
        let mut outcome = None;
        // Each take drains one sample; edge-triggered events need every queue emptied.
        while let Ok(Some((m, _))) = io.trajectory.take() {
            if let Err(e) = follower.on_trajectory(&m, Instant::now()) {
                eprintln!("mptrack-ros2: {e}");
                let r = Report {
                    level: DiagnosticStatus::ERROR,
                    status: "trajectory_refused",
                    message: format!("trajectory_refused: {e}"),
                };
                publish_report(&io, &r, &node_fqn);
            }
        }
        while let Ok(Some((m, _))) = io.steering.take() {
            follower.on_steering(m, Instant::now());
        }
        while let Ok(Some((m, _))) = io.accel.take() {
            follower.on_acceleration(m, Instant::now());
        }
        while let Ok(Some((m, _))) = io.odometry.take() {
            let o = follower.on_odometry(&m, Instant::now());
            if let Outcome::Command {
                command, planned, ..
            } = &o
            {
                if let Err(e) = io.command.publish(*command) {
                    eprintln!("mptrack-ros2: command not published: {e:?}");
                }
                if *planned && let Err(e) = io.predicted.publish(follower.predicted().clone()) {
                    eprintln!("mptrack-ros2: predicted trajectory not published: {e:?}");
                }
            }
            if !matches!(o, Outcome::Skipped) {
                outcome = Some(o);
            }
        }
        let now = Instant::now();
        if outcome.is_none() && now >= next_check {
            // No odometry stepped: say why (an input missing or stale) once a tick.
            outcome = follower.check_inputs(now);
        }
        if now >= next_check {
            next_check = now + tick;
        }
        if let Some(o) = outcome
            && let Some(r) = report(&o, &follower)
        {
            // On every change of status, and once a second otherwise; `solved` and
            // `tracking` alternate every optimizer step and are one status here.
            let key = (
                r.level,
                if r.level == DiagnosticStatus::OK {
                    "ok"
                } else {
                    r.status
                },
            );
            if last_report != Some(key) || now.duration_since(last_report_at).as_secs_f64() >= 1.0 {
                publish_report(&io, &r, &node_fqn);
                last_report = Some(key);
                last_report_at = now;
            }
        }
    }
}

/// The echo mode (`--echo`, for the tests): every message type of the node is read on
/// `/mptrack_echo/in/<Type>` and written back unchanged on `/mptrack_echo/out/<Type>`, so
/// that rclpy can check each hand-written struct against ROS's own type field by field.
pub fn echo(settings: &NodeSettings) -> Result<(), String> {
    let context = context(settings)?;
    let name = NodeName::new("/", "mptrack_echo").map_err(|e| format!("{e:?}"))?;
    let mut node = context
        .new_node(name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| format!("ROS node: {e:?}"))?;
    let mut poll = Poll::new().map_err(|e| format!("poll: {e}"))?;
    let mut pairs: Vec<Box<dyn FnMut()>> = Vec::new();
    macro_rules! pair {
        ($t:ty, $pkg:literal, $ty:literal, $token:literal) => {{
            let qos = output_qos();
            let tin = node
                .create_topic(
                    &topic_name(concat!("/mptrack_echo/in/", $ty))?,
                    MessageTypeName::new($pkg, $ty),
                    &qos,
                )
                .map_err(|e| format!("{e:?}"))?;
            let tout = node
                .create_topic(
                    &topic_name(concat!("/mptrack_echo/out/", $ty))?,
                    MessageTypeName::new($pkg, $ty),
                    &qos,
                )
                .map_err(|e| format!("{e:?}"))?;
            let mut sub: Subscription<$t> = node
                .create_subscription(&tin, Some(input_qos()))
                .map_err(|e| format!("{e:?}"))?;
            let publ: Publisher<$t> = node
                .create_publisher(&tout, Some(output_qos()))
                .map_err(|e| format!("{e:?}"))?;
            poll.registry()
                .register(&mut sub, Token($token), Interest::READABLE)
                .map_err(|e| format!("poll: {e}"))?;
            pairs.push(Box::new(move || {
                while let Ok(Some((m, _))) = sub.take() {
                    if let Err(e) = publ.publish(m) {
                        eprintln!("mptrack-ros2 --echo: {e:?}");
                    }
                }
            }));
        }};
    }
    pair!(Odometry, "nav_msgs", "Odometry", 0);
    pair!(
        AccelWithCovarianceStamped,
        "geometry_msgs",
        "AccelWithCovarianceStamped",
        1
    );
    pair!(SteeringReport, "autoware_vehicle_msgs", "SteeringReport", 2);
    pair!(Trajectory, "autoware_planning_msgs", "Trajectory", 3);
    pair!(Control, "autoware_control_msgs", "Control", 4);
    pair!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus", 5);
    let started = Instant::now();
    let mut events = Events::with_capacity(16);
    loop {
        if let Some(limit) = settings.run_for
            && started.elapsed().as_secs_f64() > limit
        {
            return Ok(());
        }
        poll.poll(&mut events, Some(Duration::from_millis(50)))
            .map_err(|e| format!("poll: {e}"))?;
        for p in pairs.iter_mut() {
            p();
        }
    }
}
