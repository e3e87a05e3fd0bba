//! What the binary says when its input or output fails: never a panic, always the file.

use std::process::{Command, Stdio};

fn mptrack() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mptrack"))
}

#[test]
fn a_full_disk_on_stdout_is_a_named_error() {
    let out_dir = std::env::temp_dir().join("mptrack_stdout_full");
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    let Ok(full) = full else {
        eprintln!("no /dev/full on this system; nothing to test");
        return;
    };
    let out = mptrack()
        .args(["optimize", "--out"])
        .arg(&out_dir)
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write to standard output"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_closed_pipe_ends_the_run_quietly() {
    let out_dir = std::env::temp_dir().join("mptrack_stdout_pipe");
    let mut child = mptrack()
        .args(["optimize", "--out"])
        .arg(&out_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before anything is read.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    // 141 = 128 + SIGPIPE, what the shell's own tools report; 0 if the run happened to
    // print nothing after the pipe closed.
    assert!(
        matches!(out.status.code(), Some(141) | Some(0)),
        "{:?}: {err}",
        out.status
    );
}

#[test]
fn an_xml_scenario_is_named_as_such() {
    let dir = std::env::temp_dir().join("mptrack_xml_scenario");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scenario.xml");
    std::fs::write(
        &file,
        "<?xml version=\"1.0\"?>\n<commonRoad></commonRoad>\n",
    )
    .unwrap();
    let out = mptrack().arg("run").arg(&file).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    // Read as CommonRoad: the error names the file, the element and its line.
    assert!(
        err.contains("scenario.xml") && err.contains("CommonRoad: line 2, <commonRoad>"),
        "{err}"
    );
}

/// `--error-format json`: one object on stderr that a program can act on.
fn json_error(toml: &str, name: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join("mptrack_json_errors");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(name);
    std::fs::write(&file, toml).unwrap();
    let out = mptrack()
        .args(["run", "--error-format", "json"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value = serde_json::from_str(err.trim()).expect("one JSON object");
    assert_eq!(v["file"], file.display().to_string());
    v
}

#[test]
fn errors_as_json_name_the_file_the_field_and_the_line() {
    let v = json_error("[optimizer]\nbeta = 2.0\n", "beta.toml");
    assert_eq!(v["kind"], "settings");
    assert_eq!(v["field"], "optimizer.beta");
    // The message says it once.
    let msg = v["error"].as_str().unwrap();
    assert_eq!(msg.matches("must be in [0, 1]").count(), 1, "{msg}");
    // The line is the one that sets the field, the value the one it holds.
    assert_eq!(v["line"], 2);
    assert_eq!(v["value"], 2.0);
    let v = json_error("[optimizer]\nbeta = \n", "syntax.toml");
    assert_eq!(v["kind"], "parse");
    assert_eq!(v["line"], 2);
    assert_eq!(v["field"], "optimizer.beta");
    // A misspelt key: the parser's position becomes the field it is in.
    let v = json_error(
        "name = \"x\"\n[simulation]\nseed = 1\n\n[feedback]\ndtt = 0.02\n",
        "typo.toml",
    );
    assert_eq!(v["kind"], "parse");
    assert_eq!(
        (v["line"].as_u64(), v["column"].as_u64()),
        (Some(6), Some(1))
    );
    assert_eq!(v["field"], "feedback.dtt");
    assert_eq!(v["value"], "dtt");
    // NaN has no JSON number: the value is given as text.
    let v = json_error("[plant.noise]\ndelta_std = nan\n", "nan.toml");
    assert_eq!(v["field"], "plant.noise.delta_std");
    assert_eq!(v["value"], "NaN");
    assert_eq!(v["line"], 2);
}

#[test]
fn errors_as_json_name_the_reference_file_line_column_and_value() {
    let dir = std::env::temp_dir().join("mptrack_json_errors_csv");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("ref.csv");
    std::fs::write(&csv, "# by hand\nt,s,y,theta,v\n0,0,0,0,10\n0.1,x,0,0,10\n").unwrap();
    let scenario = dir.join("s.toml");
    std::fs::write(&scenario, "[reference]\ncsv = \"ref.csv\"\n").unwrap();
    let out = mptrack()
        .args(["run", "--error-format", "json"])
        .arg(&scenario)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value = serde_json::from_str(err.trim()).expect("one JSON object");
    assert_eq!(v["kind"], "parse");
    assert_eq!(v["file"], csv.display().to_string());
    assert_eq!(
        (v["line"].as_u64(), v["field"].as_str()),
        (Some(4), Some("s"))
    );
    assert_eq!(v["value"], "x");
}
