//! Prints the built-in evasive lane change as TOML, every key with its default.
//!
//! `cargo run -p mptrack --example print_defaults`
fn main() {
    let sc = mptrack_sim::scenario::Scenario::evasive_lane_change();
    print!("{}", toml::to_string(&sc).expect("scenario serializes"));
}
