//! The `mptrack-ros2` binary: arguments, then the node (the crate's doc says what it does).

use clap::Parser;
use mptrack_ros2::{cli, follower, node};

fn main() {
    let argv = match cli::normalize(std::env::args().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("mptrack-ros2: {e}");
            std::process::exit(2);
        }
    };
    let args = cli::Args::parse_from(argv);
    let (settings, config, timeouts) = match cli::settings(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("mptrack-ros2: {e}");
            std::process::exit(1);
        }
    };
    let result = if args.echo {
        node::echo(&settings)
    } else {
        node::run(
            &settings,
            follower::Follower::new(config, timeouts, &settings.frame_id),
        )
    };
    if let Err(e) = result {
        eprintln!("mptrack-ros2: {e}");
        std::process::exit(1);
    }
}
