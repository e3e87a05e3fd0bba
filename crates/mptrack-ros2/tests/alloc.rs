//! The control step of the node, `Follower::on_odometry` (message → state, the controller's
//! step, the command, the predicted trajectory's points), allocates nothing; the trajectory
//! (setup) does (as for the controller: crates/mptrack-sim/tests/alloc.rs). DDS itself (RustDDS's (de)serialization of samples) is
//! outside and allocates per sample; docs/ros2.md says so.
//!
//! A counting global allocator wraps [`System`]; counting is armed per thread, only around
//! the calls measured.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Instant;

use mptrack::control::ControllerConfig;
use mptrack_ros2::follower::{Follower, Outcome, Timeouts, quaternion};
use mptrack_ros2::msgs::{
    AccelWithCovarianceStamped, Duration, Header, Odometry, Point, Pose, SteeringReport, Time,
    Trajectory, TrajectoryPoint,
};

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    if ARMED.try_with(Cell::get).unwrap_or(false) {
        COUNT.with(|c| c.set(c.get() + 1));
    }
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; `note`
// touches only const-initialised thread-locals and allocates nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<T>(f: impl FnOnce() -> T) -> (T, usize) {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let out = f();
    ARMED.with(|a| a.set(false));
    (out, COUNT.with(Cell::get))
}

/// A straight trajectory at 10 m/s along x, 0.1 s apart, 12 s, stamped at 1000 s.
fn straight() -> Trajectory {
    let points = (0..=120)
        .map(|k| {
            let t = k as f64 * 0.1;
            TrajectoryPoint {
                time_from_start: Duration {
                    sec: k / 10,
                    nanosec: (k % 10) as u32 * 100_000_000,
                },
                pose: Pose {
                    position: Point {
                        x: 10.0 * t,
                        y: 0.0,
                        z: 0.0,
                    },
                    orientation: quaternion(0.0),
                },
                longitudinal_velocity_mps: 10.0,
                ..TrajectoryPoint::default()
            }
        })
        .collect();
    Trajectory {
        header: Header {
            stamp: Time {
                sec: 1000,
                nanosec: 0,
            },
            frame_id: "map".into(),
        },
        points,
    }
}

#[test]
fn the_control_step_allocates_nothing() {
    let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
    let now = Instant::now();
    let ((), n_setup) = counted(|| f.on_trajectory(&straight(), now).unwrap());
    assert!(
        n_setup > 0,
        "setup allocates (the reference): counting is armed"
    );
    f.on_steering(SteeringReport::default(), now);
    f.on_acceleration(AccelWithCovarianceStamped::default(), now);
    let mut odom = Odometry::default();
    odom.twist.twist.linear.x = 10.0;
    let mut planned = 0;
    for k in 0..100u32 {
        let t = f64::from(k) * 0.02;
        odom.header.stamp = Time {
            sec: 1000 + (k / 50) as i32,
            nanosec: (k % 50) * 20_000_000,
        };
        odom.pose.pose.position.x = 10.0 * t;
        odom.pose.pose.position.y = 0.05;
        let (o, n) = counted(|| f.on_odometry(&odom, now));
        let Outcome::Command {
            planned: p, output, ..
        } = o
        else {
            panic!("step {k}: {o:?}");
        };
        assert!(
            output.status.as_str() == "solved" || output.status.as_str() == "tracking",
            "step {k}: {}",
            output.status.as_str()
        );
        planned += usize::from(p);
        assert_eq!(
            n,
            0,
            "step {k} ({}) allocated {n} times",
            output.status.as_str()
        );
    }
    assert!(planned >= 19, "{planned} planning steps in 2 s");
}
