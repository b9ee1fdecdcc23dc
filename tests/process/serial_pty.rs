//! The serial task against pseudo-terminals: the test holds the master side
//! (the "device"), the task opens the slave through a symlink (as a
//! `/dev/serial/by-id` link). Unplugging = closing the master; the device
//! re-enumerates on a new pty and the symlink is repointed.
#![cfg(unix)]

use crate::common;

use common::pty::AsyncPtyDevice;
use reckon::sensors::serial::{serial_task, PortState, SensorHandle, SerialConfig};

fn spawn_serial(
    c: SerialConfig,
    clock: impl Fn() -> u64 + Send + Sync + 'static,
    tx: tokio::sync::mpsc::Sender<reckon::sensors::Decoded>,
    raw: Option<tokio::sync::mpsc::Sender<reckon::sensors::serial::RawChunk>>,
) -> SensorHandle {
    let t = serial_task(c, clock, tx, raw);
    SensorHandle {
        task: tokio::spawn(t.run),
        health: t.health,
    }
}
use reckon::sensors::{Decoded, Format};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

async fn within<T>(f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(10), f)
        .await
        .expect("timed out")
}

const WRX: &[u8] = b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\r\n";

#[tokio::test]
async fn samples_startup_command_silence_and_reconnect() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("dvl");
    let device = AsyncPtyDevice::new();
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

    device.send_all(WRX);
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
    device.send_all(&WRX[..10]);
    device.send_all(&WRX[10..]);
    device.send_all(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d3\r\n");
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
    let device = AsyncPtyDevice::new();
    device.link_as(&link);
    assert_eq!(within(device.read_exactly(9)).await, b"wcp,3*74\n");
    now_us.store(3_000, Ordering::SeqCst);
    device.send_all(WRX);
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
    let device = AsyncPtyDevice::new();
    device.link_as(&link);
    within(h.health.wait_for(|s| s.opens == 1)).await.unwrap();
    device.send_all(b"$HEHDT,116.581,T*25\r\n");
    let Decoded::Heading(hd) = within(rx.recv()).await.unwrap() else {
        panic!()
    };
    assert_eq!((hd.heading_deg, hd.time_us), (116.581, 42));
    drop(rx);
    within(&mut h.task).await.unwrap();
}
