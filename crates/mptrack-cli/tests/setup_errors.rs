//! Errors of a run's or an optimization's setup name the scenario file and the field
//! (issue 20), argument errors honour `--error-format json`, and the wrong kind of file
//! gets a hint.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

const REFERENCE: &str = "
[reference]
segments = [{ duration = 10.0, speed = 10.0, steer = 0.0 }]
[simulation]
duration = 1.0
";

fn mptrack(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mptrack"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("binary runs")
}

/// `mptrack COMMAND bad.toml` with `text` fails with status 1, no panic, and every needle.
fn fails_naming(command: &str, text: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("bad.toml"), text).unwrap();
    let o = mptrack(&[command, "bad.toml", "--out", "out"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{command}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{command}: missing `{n}` in: {err}");
    }
}

#[test]
fn weights_that_are_not_strictly_convex_name_the_file_and_the_weights() {
    let text = format!("{REFERENCE}[optimizer]\ninput_weight = [0, 0]\ndifference_weights = []\n");
    for command in ["run", "optimize"] {
        fails_naming(
            command,
            &text,
            &["bad.toml", "not strictly convex", "optimizer.input_weight"],
        );
    }
}

#[test]
fn infeasible_rate_limits_name_the_file_and_the_key() {
    let text = format!("{REFERENCE}[optimizer]\nsteer_rate_limits = [0.1, 0.2]\n");
    for command in ["run", "optimize"] {
        fails_naming(
            command,
            &text,
            &["bad.toml", "optimizer.steer_rate_limits", "must contain 0"],
        );
    }
}

#[test]
fn a_reference_that_does_not_move_names_the_file() {
    let text = REFERENCE.replace("speed = 10.0", "speed = 0.0");
    for command in ["run", "optimize"] {
        fails_naming(command, &text, &["bad.toml", "does not move"]);
    }
}

#[test]
fn a_reference_too_short_for_the_horizon_names_the_file_in_optimize() {
    let text = REFERENCE.replace("duration = 10.0", "duration = 1.0");
    fails_naming(
        "optimize",
        &text,
        &[
            "bad.toml",
            "optimizer.horizon = 50",
            "covers [0.000, 1.000] s",
        ],
    );
}

#[test]
fn a_tiny_mass_is_a_mass_error() {
    let text = format!("{REFERENCE}[plant]\nmass = 1e-6\n");
    fails_naming("run", &text, &["bad.toml", "plant.mass:"]);
    // A large drag coefficient on a normal car is still the drag coefficient's.
    let text = format!("{REFERENCE}[plant]\ndrag_coefficient = 1e5\n");
    fails_naming("run", &text, &["bad.toml", "plant.drag_coefficient:"]);
}

#[test]
fn a_csv_or_a_folder_as_the_scenario_gets_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("ref.csv"), "t,s,y,theta,v\n0,0,0,0,10\n").unwrap();
    fs::write(
        dir.path().join("ref.txt"),
        "# a reference\nt,s,y,theta,v\n0,0,0,0,10\n",
    )
    .unwrap();
    fs::create_dir(dir.path().join("folder")).unwrap();
    for (file, hint) in [
        (
            "ref.csv",
            "looks like a CSV reference; pass a scenario .toml",
        ),
        (
            "ref.txt",
            "looks like a CSV reference; pass a scenario .toml",
        ),
        ("folder", "it is a folder; pass a scenario .toml"),
    ] {
        let o = mptrack(&["run", file, "--out", "out"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(hint) && err.contains(file), "{file}: {err}");
    }
}

#[test]
fn argument_errors_honour_error_format_json() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["run", "--seed", "abc", "--error-format", "json"][..],
        &["--error-format=json", "run", "--seed", "abc"][..],
    ] {
        let o = mptrack(args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        let e: serde_json::Value =
            serde_json::from_str(err.trim()).unwrap_or_else(|x| panic!("{x}: {err}"));
        assert_eq!(e["kind"], "argument");
        assert!(e["field"].as_str().unwrap().contains("--seed"), "{e}");
        assert_eq!(e["value"], "abc");
        assert!(e["error"].as_str().unwrap().contains("abc"), "{e}");
    }
    // Without the flag: clap's text, the same status.
    let o = mptrack(&["run", "--seed", "abc"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("error: invalid value 'abc'"));
    // --help is not an error.
    assert!(
        mptrack(&["run", "--help", "--error-format", "json"], dir.path())
            .status
            .success()
    );
}
