//! The `reckon` binary as a child process of a test.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a reckon gets to exit after SIGTERM. Generous: closing the
/// recorder syncs the tlog to disk, which can take seconds on a loaded
/// 2-core CI machine.
pub const SIGTERM_DEADLINE: Duration = Duration::from_secs(30);

/// How often the harness polls a child or a log file while waiting.
const POLL: Duration = Duration::from_millis(50);

/// A `Command` for the reckon binary under test.
pub fn reckon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_reckon"))
}

/// A child process killed and reaped however the test ends.
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Read lines from `stdout` until one contains `needle`, within `timeout`,
/// and return that line. Panics (with what was read) on a timeout or when
/// the stream ends first. The reader thread keeps draining the pipe
/// afterwards, so the child never blocks on a full pipe.
pub fn wait_stdout_line(
    stdout: std::process::ChildStdout,
    needle: &str,
    timeout: Duration,
) -> String {
    let (tx, rx) = std::sync::mpsc::channel();
    let needle_owned = needle.to_string();
    std::thread::spawn(move || {
        let mut seen = Vec::new();
        let mut sent = false;
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if !sent {
                if line.contains(&needle_owned) {
                    let _ = tx.send(Ok(line.clone()));
                    sent = true;
                } else {
                    seen.push(line);
                }
            }
        }
        if !sent {
            let _ = tx.send(Err(seen));
        }
    });
    match rx.recv_timeout(timeout) {
        Ok(Ok(line)) => line,
        Ok(Err(seen)) => panic!("output ended before {needle:?}: {seen:?}"),
        Err(_) => panic!("no {needle:?} within {timeout:?}"),
    }
}

/// Run `cmd` to its end (within `timeout`) with its stderr on a
/// pseudo-terminal, stdin and stdout closed; returns the exit status and
/// what it wrote to the terminal. The terminal is drained while it runs, so
/// a long log never blocks the child.
pub fn stderr_on_terminal(mut cmd: Command, timeout: Duration) -> (ExitStatus, Vec<u8>) {
    let tty = super::pty::PtyDevice::new();
    let mut child = Reaped(
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(tty.slave_stdio())
            .spawn()
            .expect("start the command"),
    );
    let t = Instant::now();
    let mut out = Vec::new();
    loop {
        out.extend(tty.read_available());
        if let Some(st) = child.0.try_wait().expect("wait") {
            out.extend(tty.read_available());
            return (st, out);
        }
        assert!(
            t.elapsed() < timeout,
            "still running after {timeout:?}; wrote {:?}",
            String::from_utf8_lossy(&out)
        );
        std::thread::sleep(POLL);
    }
}

/// A running reckon: stdin and stdout closed (unless the caller set
/// stdout), stderr — its log — written to a file.
pub struct Reckon {
    child: Child,
    log: PathBuf,
}

impl Reckon {
    /// `reckon --log info,reckon=debug run --config CONFIG`, logging to `log`.
    pub fn run(config: &Path, log: PathBuf) -> Reckon {
        let mut cmd = reckon();
        cmd.args(["--log", "info,reckon=debug", "run", "--config"])
            .arg(config)
            .stdout(Stdio::null());
        Reckon::spawn(cmd, log)
    }

    /// Spawn `cmd` (made with [`reckon`]) with stdin closed and stderr to `log`.
    pub fn spawn(mut cmd: Command, log: PathBuf) -> Reckon {
        let err = File::create(&log).expect("create the reckon log");
        let child = cmd
            .stdin(Stdio::null())
            .stderr(err)
            .spawn()
            .expect("start reckon");
        Reckon { child, log }
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The log so far, as bytes.
    pub fn log_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        if let Ok(mut f) = File::open(&self.log) {
            let _ = f.read_to_end(&mut b);
        }
        b
    }

    /// The log so far (stderr is not a terminal: no colour codes).
    pub fn log_text(&self) -> String {
        String::from_utf8_lossy(&self.log_bytes()).into_owned()
    }

    /// Wait (bounded) for a log line containing `needle`; returns the line.
    pub fn wait_log_line(&mut self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let log = self.log_text();
            if let Some(line) = log.lines().find(|l| l.contains(needle)) {
                return line.to_string();
            }
            if let Some(st) = self.child.try_wait().expect("wait") {
                panic!("reckon exited ({st}) before logging {needle:?}:\n{log}");
            }
            assert!(
                Instant::now() < deadline,
                "no log line with {needle:?} within {timeout:?}:\n{log}"
            );
            std::thread::sleep(POLL);
        }
    }

    /// Panic with the log if reckon has exited.
    pub fn assert_alive(&mut self) {
        if let Some(st) = self.child.try_wait().expect("wait") {
            panic!("reckon exited ({st}):\n{}", self.log_text());
        }
    }

    /// Resident memory (kB) from /proc.
    pub fn rss_kb(&self) -> u64 {
        let s = std::fs::read_to_string(format!("/proc/{}/status", self.child.id()))
            .expect("/proc status");
        s.lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .expect("VmRSS")
    }

    /// SIGTERM, then wait up to [`SIGTERM_DEADLINE`] for the exit; returns
    /// the status and the whole log.
    pub fn stop(&mut self) -> (ExitStatus, String) {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        let t = Instant::now();
        if let Some(st) = self.child.try_wait().expect("wait") {
            return (st, self.log_text());
        }
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("SIGTERM");
        loop {
            if let Some(st) = self.child.try_wait().expect("wait") {
                if t.elapsed() > Duration::from_secs(5) {
                    eprintln!(
                        "reckon took {:.1} s to exit after SIGTERM",
                        t.elapsed().as_secs_f64()
                    );
                }
                return (st, self.log_text());
            }
            assert!(
                t.elapsed() < SIGTERM_DEADLINE,
                "reckon did not exit {SIGTERM_DEADLINE:?} after SIGTERM:\n{}",
                self.log_text()
            );
            std::thread::sleep(POLL);
        }
    }

    /// SIGKILL (no clean shutdown) and reap.
    pub fn kill(&mut self) {
        self.child.kill().expect("SIGKILL reckon");
        let _ = self.child.wait();
    }
}

impl Drop for Reckon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
