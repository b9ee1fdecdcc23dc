//! One connection of the link task: the session loop (protocol ticks,
//! queued messages out, frames in), each received frame run through the
//! protocol and handed on, and every frame sent published to the
//! [`FrameTap`]. Split from `task.rs`; the transports and the reconnecting
//! supervisor are elsewhere.

use super::transport::{is_transient, read, Transport};
use super::{accept_frame, Clock, FrameTap, LinkCounters, LinkEvent};
use crate::link::dialect::{encode_v2, AnyMessage};
use crate::link::framing::ReceivedFrame;
use crate::link::protocol::{LinkProtocol, ProtocolEvent};
use mavlink::MavHeader;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

const TICK: Duration = Duration::from_millis(20);

/// Send one frame and publish it to the tap once it was handed to the
/// transport. `Some(reason)` when the link must be dropped.
async fn send_frame(
    t: &mut Transport,
    tap: &Option<Arc<dyn FrameTap>>,
    clock: &Clock,
    bytes: &[u8],
) -> Option<String> {
    match t.send(bytes).await {
        Ok(true) => {
            if let Some(tap) = tap {
                tap.sent(clock(), bytes);
            }
            None
        }
        Ok(false) => None,
        Err(e) if is_transient(&e) => None,
        Err(e) => Some(format!("send: {e}")),
    }
}

/// What one session borrows from the supervisor.
pub(super) struct SessionIo<'a> {
    pub(super) protocol: &'a mut LinkProtocol,
    pub(super) clock: &'a Clock,
    pub(super) events: &'a mpsc::Sender<LinkEvent>,
    pub(super) outgoing: &'a mut mpsc::Receiver<AnyMessage>,
    pub(super) shutdown: &'a mut watch::Receiver<bool>,
    pub(super) signing: &'a Option<Arc<mavlink::SigningData>>,
    pub(super) tap: &'a Option<Arc<dyn FrameTap>>,
    pub(super) counters: &'a LinkCounters,
}

/// Why a session step ended the session: `None` inside means shut down.
pub(super) type End = Option<String>;

/// Run one connection. `None`: shut down; `Some(reason)`: the link dropped.
pub(super) async fn session(mut t: Transport, mut io: SessionIo<'_>) -> End {
    io.protocol.on_connected((io.clock)());
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut buf = vec![0u8; 4096];
    loop {
        let frames = tokio::select! {
            _ = io.shutdown.changed() => return None,
            _ = tick.tick() => {
                let now = (io.clock)();
                let (msgs, evs) = io.protocol.poll(now);
                for event in evs {
                    if io.events.send(LinkEvent::Protocol { time_us: now, event }).await.is_err() {
                        return None;
                    }
                }
                for m in msgs {
                    let bytes = encode(io.signing, io.protocol.next_header(), &m);
                    if let Some(reason) = send_frame(&mut t, io.tap, io.clock, &bytes).await {
                        return Some(reason);
                    }
                }
                continue;
            }
            m = io.outgoing.recv() => {
                let m = m?;
                let bytes = encode(io.signing, io.protocol.next_header(), &m);
                tracing::trace!(msg = m_name(&m), "mavlink send");
                if let Some(reason) = send_frame(&mut t, io.tap, io.clock, &bytes).await {
                    return Some(reason);
                }
                continue;
            }
            r = read(&mut t, &mut buf) => {
                io.counters.add_framing(&t.take_counters());
                match r {
                    Ok(frames) => frames,
                    Err(e) if is_transient(&e) => continue,
                    Err(e) => return Some(format!("receive: {e}")),
                }
            },
        };
        let now = (io.clock)();
        for f in frames {
            if let Some(end) = on_frame(&mut t, &mut io, now, f).await {
                return end;
            }
        }
    }
}

/// One received frame: run through the protocol (replies sent), forwarded
/// to the application with its raw bytes when it is the vehicle's (the
/// link task's rule, `link_events_for`), counted when another system's or
/// component's. `Some(end)` ends the session.
async fn on_frame(
    t: &mut Transport,
    io: &mut SessionIo<'_>,
    now: u64,
    f: ReceivedFrame,
) -> Option<End> {
    let mut evs = Vec::new();
    let accepted = accept_frame(io.protocol, now, &f.header, &f.msg, |e| evs.push(e));
    if !accepted {
        count_ignored(io, &f.header);
    }
    for e in &evs {
        if let LinkEvent::Protocol {
            event: ProtocolEvent::OtherVehicle(_),
            ..
        } = e
        {
            io.counters.other_autopilot();
        }
    }
    for m in io.protocol.take_replies() {
        let bytes = encode(io.signing, io.protocol.next_header(), &m);
        if let Some(reason) = send_frame(t, io.tap, io.clock, &bytes).await {
            return Some(Some(reason));
        }
    }
    let frame = accepted.then_some(LinkEvent::Frame {
        time_us: now,
        header: f.header,
        msg: f.msg,
        raw: f.raw,
    });
    for ev in evs.into_iter().chain(frame) {
        if io.events.send(ev).await.is_err() {
            return Some(None);
        }
    }
    None
}

/// A frame the protocol refused: heard before a vehicle was bound, or,
/// once it is, another system's or another component's of its system.
fn count_ignored(io: &SessionIo<'_>, h: &MavHeader) {
    let Some(v) = io.protocol.vehicle() else {
        io.counters.unbound();
        return;
    };
    if h.system_id != v.system_id as u32 {
        io.counters.ignored(true);
    } else if h.component_id != v.component_id {
        io.counters.ignored(false);
    }
}

fn encode(
    signing: &Option<Arc<mavlink::SigningData>>,
    header: MavHeader,
    m: &AnyMessage,
) -> Vec<u8> {
    match signing {
        Some(s) => crate::link::dialect::encode_v2_signed(header, m, s),
        None => encode_v2(header, m),
    }
}

fn m_name(m: &AnyMessage) -> &'static str {
    use mavlink::Message;
    m.message_name()
}
