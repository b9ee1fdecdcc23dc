//! The link task: one tokio task owning the autopilot port. It connects
//! (reconnecting with capped back-off), runs the sans-IO [`LinkProtocol`]
//! (heartbeat, stream requests, vehicle and reboot tracking), forwards the
//! vehicle's frames and sends what the application queues.
//!
//! ```text
//! app ──outgoing (mpsc, bounded)──▶ link task ──bytes──▶ autopilot
//! app ◀──events (mpsc, bounded)──── link task ◀─bytes── autopilot
//!                                        │
//!                                        └──▶ FrameTap (recorder): every frame
//!                                             handed to the transport
//! ```
//!
//! A frame received from the vehicle travels to the application with its
//! bytes exactly as they arrived (`LinkEvent::Frame::raw`, MAVLink 1 or 2,
//! signature kept), so the application records it in the very order in
//! which the navigator uses it — which is what makes a replay exact.
//!
//! [`link_task`] returns the channels and the task's future; the caller
//! (the application) spawns it. Here: the public types, the supervisor
//! (reconnect with back-off) and the sans-IO rule for a received frame;
//! one connection's loop is in `task/session.rs`, the transports (connect,
//! read, send per URL kind) in `task/transport.rs`.

use crate::link::dialect::AnyMessage;
use crate::link::framing::ReceivedFrame;
use crate::link::protocol::{LinkProtocol, ProtocolConfig, ProtocolEvent};
use crate::link::url::LinkUrl;
use mavlink::MavHeader;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

mod counters;
mod session;
mod transport;

pub use counters::{LinkCounters, LinkStats};

use session::{session, SessionIo};
use transport::{connect, Listener};

/// Injected clock: host monotonic time in µs.
pub type Clock = Arc<dyn Fn() -> u64 + Send + Sync>;

#[derive(Clone)]
pub struct LinkTaskConfig {
    pub url: LinkUrl,
    pub protocol: ProtocolConfig,
    pub reconnect_max: Duration,
    /// MAVLink 2 signing: sign everything sent, verify what is received.
    pub signing: Option<Arc<mavlink::SigningData>>,
    /// Who is told of every frame received and sent (the flight recorder).
    pub tap: Option<Arc<dyn FrameTap>>,
}

/// A subscriber to the frames the link task sends: each frame once it was
/// handed to the transport (written to the stream, or sent to a known UDP
/// peer); a message dropped before that is never published. Called on the
/// link task: it must never block (the recorder queues without waiting and
/// counts drops).
pub trait FrameTap: Send + Sync {
    fn sent(&self, time_us: u64, frame: &[u8]);
}

#[allow(clippy::large_enum_variant)] // frames move by value; no allocation per frame
#[derive(Debug, Clone)]
pub enum LinkEvent {
    Connected {
        peer: String,
    },
    Disconnected {
        reason: String,
    },
    /// A frame from the vehicle's autopilot, stamped on receipt, with its
    /// bytes as they arrived.
    Frame {
        time_us: u64,
        header: MavHeader,
        msg: AnyMessage,
        raw: Vec<u8>,
    },
    Protocol {
        time_us: u64,
        event: ProtocolEvent,
    },
}

pub struct LinkHandle {
    pub events: mpsc::Receiver<LinkEvent>,
    pub outgoing: mpsc::Sender<AnyMessage>,
    /// What the link met besides the vehicle's frames (framing, signing,
    /// other systems), counted by the task.
    pub counters: Arc<LinkCounters>,
}

const CHANNEL_DEPTH: usize = 256;
const BACKOFF_START: Duration = Duration::from_millis(200);

/// The link task: its channels, and the future to spawn.
pub fn link_task(
    cfg: LinkTaskConfig,
    clock: Clock,
    shutdown: watch::Receiver<bool>,
) -> (
    LinkHandle,
    impl std::future::Future<Output = ()> + Send + 'static,
) {
    let (ev_tx, ev_rx) = mpsc::channel(CHANNEL_DEPTH);
    let (out_tx, out_rx) = mpsc::channel(CHANNEL_DEPTH);
    let counters = Arc::new(LinkCounters::default());
    (
        LinkHandle {
            events: ev_rx,
            outgoing: out_tx,
            counters: counters.clone(),
        },
        supervise(cfg, clock, ev_tx, out_rx, shutdown, counters),
    )
}

async fn supervise(
    cfg: LinkTaskConfig,
    clock: Clock,
    events: mpsc::Sender<LinkEvent>,
    mut outgoing: mpsc::Receiver<AnyMessage>,
    mut shutdown: watch::Receiver<bool>,
    counters: Arc<LinkCounters>,
) {
    let mut protocol = LinkProtocol::new(cfg.protocol.clone());
    let mut listener = Listener { tcp: None };
    let mut backoff = BACKOFF_START;
    loop {
        if *shutdown.borrow() {
            return;
        }
        let attempt = tokio::select! {
            r = connect(&cfg.url, &mut listener, &cfg.signing) => Some(r),
            _ = shutdown.changed() => None,
        };
        match attempt {
            None => return,
            Some(Ok((transport, peer))) => {
                tracing::info!(url = %cfg.url, %peer, "mavlink connected");
                backoff = BACKOFF_START;
                // Whatever queued while disconnected is stale.
                while outgoing.try_recv().is_ok() {}
                if events.send(LinkEvent::Connected { peer }).await.is_err() {
                    return;
                }
                let io = SessionIo {
                    protocol: &mut protocol,
                    clock: &clock,
                    events: &events,
                    outgoing: &mut outgoing,
                    shutdown: &mut shutdown,
                    signing: &cfg.signing,
                    tap: &cfg.tap,
                    counters: &counters,
                };
                let reason = session(transport, io).await;
                match reason {
                    None => return,
                    Some(reason) => {
                        tracing::warn!(url = %cfg.url, %reason, "mavlink link dropped");
                        if events
                            .send(LinkEvent::Disconnected { reason })
                            .await
                            .is_err()
                        {
                            return;
                        }
                    }
                }
            }
            Some(Err(e)) => {
                tracing::warn!(url = %cfg.url, error = %e, retry_in_ms = backoff.as_millis() as u64, "mavlink connect failed");
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = shutdown.changed() => return,
        }
        backoff = (backoff * 2).min(cfg.reconnect_max);
    }
}

/// The link task's rule for one received frame, sans-IO: the protocol's
/// events (vehicle found, lost, rebooted) first, then the frame itself if
/// it is the vehicle's. The replay applies the same rule to recorded frames
/// (through [`accept_frame`], which hands the frame on by reference).
pub fn link_events_for(
    protocol: &mut LinkProtocol,
    now: u64,
    f: ReceivedFrame,
) -> impl Iterator<Item = LinkEvent> {
    let mut events = Vec::new();
    let accepted = accept_frame(protocol, now, &f.header, &f.msg, |e| events.push(e));
    // An iterator, not a second Vec: no allocation for an ordinary frame.
    events
        .into_iter()
        .chain(accepted.then_some(LinkEvent::Frame {
            time_us: now,
            header: f.header,
            msg: f.msg,
            raw: f.raw,
        }))
}

/// [`link_events_for`] without moving the frame: each protocol event is
/// given to `event` first; then the answer says whether the frame is the
/// vehicle's, to be handled as a [`LinkEvent::Frame`] would be.
pub fn accept_frame(
    protocol: &mut LinkProtocol,
    now: u64,
    header: &MavHeader,
    msg: &AnyMessage,
    mut event: impl FnMut(LinkEvent),
) -> bool {
    let (accepted, evs) = protocol.accept(now, header, msg);
    for e in evs {
        event(LinkEvent::Protocol {
            time_us: now,
            event: e,
        });
    }
    accepted
}

#[cfg(test)]
mod datagram_tests;

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::link::dialect::encode_v2;
    use crate::link::framing::FrameBuffer;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpListener;

    struct TestLink {
        events: mpsc::Receiver<LinkEvent>,
        #[allow(dead_code)] // kept open: a dropped sender ends the session
        outgoing: mpsc::Sender<AnyMessage>,
        join: tokio::task::JoinHandle<()>,
    }

    /// Tests spawn the link task themselves, as the application does.
    fn spawn_for_test(cfg: LinkTaskConfig, clock: Clock, stop: watch::Receiver<bool>) -> TestLink {
        let (h, fut) = link_task(cfg, clock, stop);
        TestLink {
            events: h.events,
            outgoing: h.outgoing,
            join: tokio::spawn(fut),
        }
    }
    use crate::sim::autopilot::{SimAutopilot, SimAutopilotConfig, TruthState};

    pub(super) fn clock() -> Clock {
        let start = std::time::Instant::now();
        Arc::new(move || start.elapsed().as_micros() as u64)
    }

    pub(super) fn cfg(url: LinkUrl) -> LinkTaskConfig {
        LinkTaskConfig {
            url,
            protocol: ProtocolConfig {
                system_id: None,
                component_id: 191,
                heartbeat_period_us: 1_000_000,
                stream_interval_us: 100_000,
                // The task's mechanics; the start window is link::protocol's
                // (and tests/process/vehicles.rs's).
                bind_window_us: 0,
            },
            reconnect_max: Duration::from_millis(500),
            signing: None,
            tap: None,
        }
    }

    fn still(_t: f64) -> TruthState {
        TruthState {
            lat_deg: 1.0,
            lon_deg: 2.0,
            depth_m: 5.0,
            heading_deg: 90.0,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: 1_767_225_600_000_000,
        }
    }

    fn interval_requests(rx: &[crate::sim::autopilot::Received]) -> usize {
        rx.iter()
            .filter(|r| {
                matches!(
                    &r.msg,
                    AnyMessage::Apm(crate::link::dialect::apm::MavMessage::COMMAND_LONG(_))
                )
            })
            .count()
    }

    #[tokio::test]
    async fn heartbeats_requests_streams_and_again_after_a_reboot() {
        let sim = SimAutopilot::start(SimAutopilotConfig::default(), still)
            .await
            .unwrap();
        let (stop_tx, stop) = watch::channel(false);
        let mut link = spawn_for_test(cfg(LinkUrl::UdpOut(sim.addr())), clock(), stop);
        let n = crate::link::protocol::STREAMS.len();
        let rx = sim
            .wait_for(Duration::from_secs(5), |rx| {
                interval_requests(rx) >= n && rx.iter().any(|r| r.msg_id() == 0)
            })
            .await
            .expect("heartbeat and stream requests");
        // Our heartbeat carries the vehicle's system id once learned.
        assert!(rx
            .iter()
            .filter(|r| r.msg_id() == 0)
            .all(|r| r.header.component_id == 191));
        // Drain the events as the navigator task would (a full channel stalls the link).
        let (ptx, mut prx) = mpsc::unbounded_channel();
        let mut events = std::mem::replace(&mut link.events, mpsc::channel(1).1);
        tokio::spawn(async move {
            while let Some(ev) = events.recv().await {
                match ev {
                    LinkEvent::Protocol { event, .. } => {
                        let _ = ptx.send(Ok(event));
                    }
                    LinkEvent::Frame { header, .. } => {
                        let _ = ptx.send(Err((header.system_id, header.component_id)));
                    }
                    _ => {}
                }
            }
        });
        let (mut found, mut frames) = (false, 0);
        while !(found && frames > 5) {
            match tokio::time::timeout(Duration::from_secs(5), prx.recv())
                .await
                .expect("events")
                .expect("open")
            {
                Ok(ProtocolEvent::VehicleFound(v)) => {
                    assert_eq!(v.system_id, 1);
                    found = true;
                }
                Err(ids) => {
                    assert_eq!(ids, (1, 1));
                    frames += 1;
                }
                Ok(_) => {}
            }
        }
        // A real autopilot has been up for seconds before it reboots (backsteps
        // under 1 s are taken for reordering, not reboots).
        sim.wait_for(Duration::from_secs(5), |rx| {
            rx.iter().any(|r| r.time_s > 2.0)
        })
        .await
        .expect("time passes");
        sim.reboot();
        sim.wait_for(Duration::from_secs(5), |rx| interval_requests(rx) >= 2 * n)
            .await
            .expect("streams re-requested after the reboot");
        while !matches!(
            tokio::time::timeout(Duration::from_secs(5), prx.recv())
                .await
                .expect("events")
                .expect("open"),
            Ok(ProtocolEvent::VehicleRebooted)
        ) {}
        stop_tx.send(true).unwrap();
        tokio::time::timeout(Duration::from_secs(2), link.join)
            .await
            .expect("link task ends on shutdown")
            .unwrap();
    }

    /// Collects what the link task says it sent.
    #[derive(Default)]
    struct SentFrames(std::sync::Mutex<Vec<Vec<u8>>>);

    impl FrameTap for SentFrames {
        fn sent(&self, _time_us: u64, frame: &[u8]) {
            self.0.lock().unwrap().push(frame.to_vec());
        }
    }

    #[tokio::test]
    async fn a_message_dropped_on_a_full_queue_never_reaches_the_tap() {
        use crate::link::dialect::apm;
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (_stop_tx, stop) = watch::channel(false);
        let tap = Arc::new(SentFrames::default());
        let mut c = cfg(LinkUrl::TcpOut {
            host: "127.0.0.1".into(),
            port: addr.port(),
        });
        c.tap = Some(tap.clone());
        let mut link = spawn_for_test(c, clock(), stop);
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
            .await
            .expect("connect")
            .unwrap();
        // Messages queued before the session starts are stale and dropped:
        // start once the link says it is connected.
        loop {
            match tokio::time::timeout(Duration::from_secs(5), link.events.recv()).await {
                Ok(Some(LinkEvent::Connected { .. })) => break,
                Ok(Some(_)) => continue,
                other => panic!("no Connected event: {other:?}"),
            }
        }
        // The autopilot does not read: the socket buffers fill, the link
        // task blocks in its write, its queue fills, and further messages
        // are refused at the queue — as the run loop's try_send sees them.
        let (mut queued, mut dropped) = (0u64, 0u64);
        for i in 0..200_000u32 {
            let m = AnyMessage::Apm(apm::MavMessage::NAMED_VALUE_FLOAT(
                apm::NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: i,
                    value: i as f32,
                    name: "DR_SIG".into(),
                },
            ));
            match link.outgoing.try_send(m) {
                Ok(()) => queued += 1,
                Err(_) => dropped += 1,
            }
            if i % 1000 == 0 {
                tokio::task::yield_now().await;
            }
        }
        assert!(dropped > 0, "the queue never filled ({queued} queued)");
        // Now read everything that was written.
        let mut fb = FrameBuffer::new();
        let mut got = Vec::new();
        let mut buf = vec![0u8; 65536];
        let mut sent_values = std::collections::BTreeSet::new();
        while let Ok(Ok(n)) =
            tokio::time::timeout(Duration::from_millis(500), s.read(&mut buf)).await
        {
            if n == 0 {
                break;
            }
            for f in fb.push(&buf[..n]) {
                if let AnyMessage::Apm(apm::MavMessage::NAMED_VALUE_FLOAT(v)) = &f.msg {
                    sent_values.insert(v.time_boot_ms);
                }
                got.push(f.raw);
            }
        }
        let tapped = tap.0.lock().unwrap().clone();
        // What the tap saw is exactly what reached the autopilot, in order:
        // no dropped message, and every queued one.
        assert_eq!(tapped, got);
        assert_eq!(sent_values.len() as u64, queued, "{dropped} dropped");
    }

    #[tokio::test]
    async fn tcp_link_reconnects_after_the_peer_drops_it() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (_stop_tx, stop) = watch::channel(false);
        let mut link = spawn_for_test(
            cfg(LinkUrl::TcpOut {
                host: "127.0.0.1".into(),
                port: addr.port(),
            }),
            clock(),
            stop,
        );
        for round in 0..2 {
            let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
                .await
                .expect("connect")
                .unwrap();
            // A heartbeat arrives on every connection.
            let mut fb = FrameBuffer::new();
            let mut buf = [0u8; 512];
            let got = tokio::time::timeout(Duration::from_secs(3), async {
                loop {
                    let n = s.read(&mut buf).await.unwrap();
                    assert!(n > 0, "round {round}: closed");
                    if fb
                        .push(&buf[..n])
                        .iter()
                        .any(|f| mavlink::Message::message_id(&f.msg) == 0)
                    {
                        break;
                    }
                }
            })
            .await;
            assert!(got.is_ok(), "round {round}: no heartbeat");
            drop(s); // the autopilot side drops the link
        }
        let mut connected = 0;
        let mut dropped = 0;
        while let Ok(Some(ev)) =
            tokio::time::timeout(Duration::from_millis(2000), link.events.recv()).await
        {
            match ev {
                LinkEvent::Connected { .. } => connected += 1,
                LinkEvent::Disconnected { .. } => dropped += 1,
                _ => {}
            }
        }
        assert!(
            connected >= 2 && dropped >= 1,
            "connected {connected}, dropped {dropped}"
        );
    }

    #[tokio::test]
    async fn signed_link_signs_everything_and_ignores_unsigned_autopilot_frames() {
        use crate::link::dialect::{apm, encode_v2_signed};
        use mavlink::{SigningConfig, SigningData};
        let key = [5u8; 32];
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let (_stop_tx, stop) = watch::channel(false);
        let mut c = cfg(LinkUrl::TcpOut {
            host: "127.0.0.1".into(),
            port,
        });
        c.signing = Some(Arc::new(SigningData::from_config(SigningConfig::new(
            key, 9, true, false,
        ))));
        let mut link = spawn_for_test(c, clock(), stop);
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
            .await
            .unwrap()
            .unwrap();
        // What reckon sends verifies with the key (and only with it).
        let verify = Arc::new(SigningData::from_config(SigningConfig::new(
            key, 0, true, false,
        )));
        let mut good = FrameBuffer::with_signing(Some(verify));
        let mut wrong = FrameBuffer::with_signing(Some(Arc::new(SigningData::from_config(
            SigningConfig::new([6u8; 32], 0, true, false),
        ))));
        let mut buf = [0u8; 1024];
        let n = tokio::time::timeout(Duration::from_secs(3), s.read(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            good.push(&buf[..n]).len(),
            1,
            "heartbeat signed with the key"
        );
        assert!(wrong.push(&buf[..n]).is_empty());
        // An unsigned vehicle heartbeat is ignored, a signed one is taken.
        let hb = AnyMessage::Apm(apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }));
        let h = MavHeader {
            system_id: 4,
            component_id: 1,
            sequence: 0,
        };
        s.write_all(&encode_v2(h, &hb)).await.unwrap();
        let autopilot = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let found = tokio::time::timeout(Duration::from_secs(3), async {
            let mut sent_signed = false;
            loop {
                if let Ok(Some(ev)) =
                    tokio::time::timeout(Duration::from_millis(500), link.events.recv()).await
                {
                    if let LinkEvent::Protocol {
                        event: ProtocolEvent::VehicleFound(v),
                        ..
                    } = ev
                    {
                        return (sent_signed, v.system_id);
                    }
                } else if !sent_signed {
                    s.write_all(&encode_v2_signed(h, &hb, &autopilot))
                        .await
                        .unwrap();
                    sent_signed = true;
                }
            }
        })
        .await
        .expect("vehicle found from the signed heartbeat");
        assert_eq!(found, (true, 4), "the unsigned heartbeat must not count");
    }

    #[tokio::test]
    async fn udpin_learns_its_peer_only_from_verified_frames() {
        use crate::link::dialect::{apm, encode_v2_signed};
        use mavlink::{SigningConfig, SigningData};
        let key = [7u8; 32];
        let (_stop_tx, stop) = watch::channel(false);
        let mut c = cfg(LinkUrl::UdpIn("127.0.0.1:0".parse().unwrap()));
        c.signing = Some(Arc::new(SigningData::from_config(SigningConfig::new(
            key, 2, true, false,
        ))));
        let mut link = spawn_for_test(c, clock(), stop);
        let port: u16 = loop {
            match tokio::time::timeout(Duration::from_secs(3), link.events.recv()).await {
                Ok(Some(LinkEvent::Connected { peer })) => {
                    break peer.rsplit(':').next().unwrap().parse().unwrap()
                }
                Ok(Some(_)) => {}
                other => panic!("no Connected event: {other:?}"),
            }
        };
        let to = format!("127.0.0.1:{port}");
        let vehicle = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let intruder = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let hb = AnyMessage::Apm(apm::MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_SUBMARINE,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }));
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let signed = encode_v2_signed(
            h,
            &hb,
            &SigningData::from_config(SigningConfig::new(key, 1, true, false)),
        );
        vehicle.send_to(&signed, &to).await.unwrap();
        // Later: garbage and an unsigned heartbeat from another host.
        tokio::time::sleep(Duration::from_millis(100)).await;
        intruder.send_to(b"\xfd\x09garbage", &to).await.unwrap();
        intruder.send_to(&encode_v2(h, &hb), &to).await.unwrap();
        let mut buf = [0u8; 512];
        // Drain what was sent before the intruder spoke, then the next
        // heartbeat (1 Hz) must still reach the vehicle, none the intruder.
        tokio::time::sleep(Duration::from_millis(300)).await;
        while vehicle.try_recv_from(&mut buf).is_ok() {}
        let (n, _) = tokio::time::timeout(Duration::from_secs(3), vehicle.recv_from(&mut buf))
            .await
            .expect("reckon keeps sending to the verified peer")
            .unwrap();
        assert!(n > 0);
        assert!(
            intruder.try_recv_from(&mut buf).is_err(),
            "nothing goes to the intruder"
        );
    }
}
