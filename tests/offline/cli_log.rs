//! Log colour: the real binary colours its human-readable log only when
//! stderr is a terminal and `NO_COLOR` is unset or empty (no-color.org).
//! `reckon sim` is the fast command that logs: its first line is INFO.

use crate::common;

use common::process::{reckon, stderr_on_terminal};
use std::process::{Command, Stdio};
use std::time::Duration;

const ESC: u8 = 0x1b;
const TIMEOUT: Duration = Duration::from_secs(120);

/// `reckon --log info sim [extra]` without NO_COLOR from the test's environment.
fn sim(extra: &[&str]) -> Command {
    let mut cmd = reckon();
    cmd.args(["--log", "info", "sim"])
        .args(extra)
        .env_remove("NO_COLOR")
        .env_remove("RECKON_LOG");
    cmd
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn piped_stderr_has_no_escape_codes() {
    let out = sim(&[])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("run reckon sim");
    let err = &out.stderr;
    assert!(out.status.success(), "{}", text(err));
    assert!(text(err).contains("INFO"), "no log line: {}", text(err));
    assert!(
        !err.contains(&ESC),
        "escape codes in a pipe: {:?}",
        text(err)
    );
}

#[test]
fn terminal_stderr_is_coloured() {
    let (status, err) = stderr_on_terminal(sim(&[]), TIMEOUT);
    assert!(status.success(), "{}", text(&err));
    assert!(text(&err).contains("INFO"), "no log line: {}", text(&err));
    assert!(
        err.contains(&ESC),
        "no colour on a terminal: {:?}",
        text(&err)
    );
}

#[test]
fn no_color_switches_colour_off_on_a_terminal() {
    let mut cmd = sim(&[]);
    cmd.env("NO_COLOR", "1");
    let (status, err) = stderr_on_terminal(cmd, TIMEOUT);
    assert!(status.success(), "{}", text(&err));
    assert!(text(&err).contains("INFO"), "no log line: {}", text(&err));
    assert!(
        !err.contains(&ESC),
        "escape codes with NO_COLOR=1: {:?}",
        text(&err)
    );
}

#[test]
fn an_empty_no_color_is_unset() {
    let mut cmd = sim(&[]);
    cmd.env("NO_COLOR", "");
    let (status, err) = stderr_on_terminal(cmd, TIMEOUT);
    assert!(status.success(), "{}", text(&err));
    assert!(
        err.contains(&ESC),
        "empty NO_COLOR must not switch colour off"
    );
}

#[test]
fn json_logs_on_a_terminal_are_plain_json_lines() {
    let (status, err) = stderr_on_terminal(sim(&["--log-json"]), TIMEOUT);
    assert!(status.success(), "{}", text(&err));
    assert!(
        !err.contains(&ESC),
        "escape codes in JSON: {:?}",
        text(&err)
    );
    let lines: Vec<serde_json::Value> = text(&err)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l:?}")))
        .collect();
    assert!(
        lines.iter().any(|l| l["level"] == "INFO"),
        "no INFO line: {lines:?}"
    );
}
