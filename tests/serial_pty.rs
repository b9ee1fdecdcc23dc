//! The serial task against pseudo-terminals: the test holds the master side
//! (the "device"), the task opens the slave through a symlink (as a
//! `/dev/serial/by-id` link). Unplugging = closing the master; the device
//! re-enumerates on a new pty and the symlink is repointed.
#![cfg(unix)]

use reckon::sensors::serial::{spawn_serial, PortState, SerialConfig};
use reckon::sensors::{Decoded, Format};
use std::fs::File;
use std::io::Write;
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::unix::AsyncFd;
use tokio::sync::mpsc;

async fn within<T>(f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(10), f)
        .await
        .expect("timed out")
}

/// A fake device: the master side of a pty.
struct Device {
    master: AsyncFd<File>,
    _slave: OwnedFd,
    slave_path: PathBuf,
}

impl Device {
    fn new() -> Device {
        let pty = nix::pty::openpty(None, None).expect("openpty");
        let mut t = nix::sys::termios::tcgetattr(&pty.slave).unwrap();
        nix::sys::termios::cfmakeraw(&mut t);
        nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
        let slave_path = nix::unistd::ttyname(&pty.slave).unwrap();
        let flags =
            nix::fcntl::fcntl(pty.master.as_raw_fd(), nix::fcntl::FcntlArg::F_GETFL).unwrap();
        let flags = nix::fcntl::OFlag::from_bits_truncate(flags) | nix::fcntl::OFlag::O_NONBLOCK;
        nix::fcntl::fcntl(pty.master.as_raw_fd(), nix::fcntl::FcntlArg::F_SETFL(flags)).unwrap();
        // `AsyncFd::new` is deprecated for types that may not own their fd;
        // a `File` does (and `register` would need `unsafe`).
        #[allow(deprecated)]
        let master = AsyncFd::new(File::from(pty.master)).unwrap();
        Device {
            master,
            _slave: pty.slave,
            slave_path,
        }
    }

    fn link_as(&self, link: &Path) {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&self.slave_path, link).unwrap();
    }

    fn send(&self, bytes: &[u8]) {
        self.master.get_ref().write_all(bytes).unwrap();
    }

    /// Read until `want` bytes arrived.
    async fn read_exactly(&self, want: usize) -> Vec<u8> {
        use std::io::Read;
        let mut got = Vec::new();
        while got.len() < want {
            let mut guard = self.master.readable().await.unwrap();
            let mut buf = [0u8; 256];
            match guard.try_io(|f| f.get_ref().read(&mut buf)) {
                Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
                Ok(Err(e)) => panic!("master read: {e}"),
                Err(_would_block) => continue,
            }
        }
        got
    }
}

const WRX: &[u8] = b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\r\n";

#[tokio::test]
async fn samples_startup_command_silence_and_reconnect() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("dvl");
    let device = Device::new();
    device.link_as(&link);

    let now_us = Arc::new(AtomicU64::new(1_000));
    let clock = {
        let now_us = now_us.clone();
        move || now_us.load(Ordering::SeqCst)
    };
    let mut config = SerialConfig::new(link.to_string_lossy(), Format::WlSerial);
    config.startup_commands = vec!["wcp,3".into()];
    config.silent_after_s = 0.3;
    config.reopen_min_s = 0.02;
    config.reopen_max_s = 0.2;
    let (tx, mut rx) = mpsc::channel(16);
    let (raw_tx, mut raw_rx) = mpsc::channel(16);
    let mut h = spawn_serial(config, clock, tx, Some(raw_tx));

    // The start-up command, with its CRC, in one piece.
    assert_eq!(within(device.read_exactly(9)).await, b"wcp,3*74\n");

    device.send(WRX);
    let Decoded::Dvl(s) = within(rx.recv()).await.unwrap() else {
        panic!("expected a DVL sample")
    };
    assert_eq!(s.time_us, 1_000, "stamped by the injected clock");
    assert_eq!(s.velocity_frd_m_s, [0.007, 0.017, 0.006]);
    let raw = within(raw_rx.recv()).await.unwrap();
    assert!(!raw.bytes.is_empty());
    // (Counters, not the state: under load the state may already be Silent.)
    within(
        h.health
            .wait_for(|s| s.samples == 1 && s.last_sample_time_us == Some(1_000) && s.opens == 1),
    )
    .await
    .unwrap();

    // A line split over two writes, and a bad one.
    now_us.store(2_000, Ordering::SeqCst);
    device.send(&WRX[..10]);
    device.send(&WRX[10..]);
    device.send(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d3\r\n");
    let Decoded::Dvl(s) = within(rx.recv()).await.unwrap() else {
        panic!()
    };
    assert_eq!(s.time_us, 2_000);
    within(h.health.wait_for(|s| s.rejects.bad_checksum == 1))
        .await
        .unwrap();

    // Nothing more: silent.
    within(h.health.wait_for(|s| s.state == PortState::Silent))
        .await
        .unwrap();

    // Unplug: the task sees the port fail.
    drop(device);
    within(h.health.wait_for(|s| s.state == PortState::Disconnected))
        .await
        .unwrap();

    // Re-enumerated on a new pty behind the same link: reopened, command resent.
    let device = Device::new();
    device.link_as(&link);
    assert_eq!(within(device.read_exactly(9)).await, b"wcp,3*74\n");
    now_us.store(3_000, Ordering::SeqCst);
    device.send(WRX);
    let Decoded::Dvl(s) = within(rx.recv()).await.unwrap() else {
        panic!()
    };
    assert_eq!(s.time_us, 3_000);
    {
        let health = h.health.borrow();
        assert!(health.opens >= 2, "{health:?}");
        assert_eq!(health.samples, 3);
        assert_eq!(health.rejects.bad_checksum, 1, "counters survive a reopen");
    }

    // The consumer goes away: the task ends.
    drop(rx);
    within(&mut h.task).await.unwrap();
}

#[tokio::test]
async fn missing_port_retries_until_it_appears() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("gyro");
    let mut config = SerialConfig::new(link.to_string_lossy(), Format::Nmea);
    config.reopen_min_s = 0.01;
    config.reopen_max_s = 0.05;
    let (tx, mut rx) = mpsc::channel(16);
    let mut h = spawn_serial(config, || 42, tx, None);
    within(
        h.health
            .wait_for(|s| s.state == PortState::Disconnected && s.last_error.is_some()),
    )
    .await
    .unwrap();
    let device = Device::new();
    device.link_as(&link);
    within(h.health.wait_for(|s| s.opens == 1)).await.unwrap();
    device.send(b"$HEHDT,116.581,T*25\r\n");
    let Decoded::Heading(hd) = within(rx.recv()).await.unwrap() else {
        panic!()
    };
    assert_eq!((hd.heading_deg, hd.time_us), (116.581, 42));
    drop(rx);
    within(&mut h.task).await.unwrap();
}
