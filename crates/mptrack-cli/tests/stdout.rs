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
    assert!(err.contains("scenario.xml") && err.contains("XML"), "{err}");
}
