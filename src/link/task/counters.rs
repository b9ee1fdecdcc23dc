//! The link's counters: what the framer met besides the frames it took
//! (bytes skipped; candidates rejected by CRC or for an unknown id; frames
//! dropped by signature verification or by the dialect) and the frames of
//! other systems and components the link task ignored. Counted on the link
//! task, read by the run loop (the stats line, the status page) and by
//! `reckon check`; shared as relaxed atomics, so that neither side waits.

use crate::link::framing::FrameCounters;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// The counters as one reading (totals since the link task started, over
/// every connection).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    /// Frames the framer took (CRC-valid, decoded, signature verified if on).
    pub frames: u64,
    /// Bytes skipped: junk, and the first byte of every rejected candidate.
    pub skipped_bytes: u64,
    /// Candidates of a known id whose CRC failed (a corrupted frame, or a
    /// start marker inside junk).
    pub crc_failed: u64,
    /// Candidates of an id this build does not know (another dialect's
    /// frame, or junk).
    pub unknown_id: u64,
    /// Frames dropped by MAVLink 2 signature verification.
    pub bad_signature: u64,
    /// CRC-valid frames the dialect refuses (an enum value it lacks).
    pub undecodable: u64,
    /// Frames of another system than the vehicle's, ignored.
    pub other_system: u64,
    /// Frames of the vehicle's system but another component (a camera,
    /// a gimbal, another companion), ignored.
    pub other_component: u64,
    /// Frames heard while no vehicle was bound (the start window, or
    /// several autopilots heard with `system_id` unset), not used.
    pub unbound: u64,
    /// Autopilots heard other than the vehicle (each counted once).
    pub other_autopilots: u64,
}

impl LinkStats {
    /// Frames that reached reckon but were not used or were refused:
    /// what a healthy link keeps near zero besides the other systems'.
    pub fn rejected(&self) -> u64 {
        self.crc_failed + self.unknown_id + self.bad_signature + self.undecodable
    }
}

/// The shared counters (one per link task, behind an `Arc`).
#[derive(Debug, Default)]
pub struct LinkCounters {
    frames: AtomicU64,
    skipped_bytes: AtomicU64,
    crc_failed: AtomicU64,
    unknown_id: AtomicU64,
    bad_signature: AtomicU64,
    undecodable: AtomicU64,
    other_system: AtomicU64,
    other_component: AtomicU64,
    unbound: AtomicU64,
    other_autopilots: AtomicU64,
}

impl LinkCounters {
    /// Add what a framer counted.
    pub fn add_framing(&self, c: &FrameCounters) {
        let add = |a: &AtomicU64, v: u64| {
            if v > 0 {
                a.fetch_add(v, Relaxed);
            }
        };
        add(&self.frames, c.frames);
        add(&self.skipped_bytes, c.skipped_bytes);
        add(&self.crc_failed, c.crc_failed);
        add(&self.unknown_id, c.unknown_id);
        add(&self.bad_signature, c.bad_signature);
        add(&self.undecodable, c.undecodable);
    }

    /// One frame the link task ignored: of another system, or of another
    /// component of the vehicle's system.
    pub fn ignored(&self, other_system: bool) {
        if other_system {
            self.other_system.fetch_add(1, Relaxed);
        } else {
            self.other_component.fetch_add(1, Relaxed);
        }
    }

    /// One frame heard while no vehicle was bound.
    pub fn unbound(&self) {
        self.unbound.fetch_add(1, Relaxed);
    }

    /// Another autopilot than the vehicle was heard.
    pub fn other_autopilot(&self) {
        self.other_autopilots.fetch_add(1, Relaxed);
    }

    /// The counters now.
    pub fn read(&self) -> LinkStats {
        LinkStats {
            frames: self.frames.load(Relaxed),
            skipped_bytes: self.skipped_bytes.load(Relaxed),
            crc_failed: self.crc_failed.load(Relaxed),
            unknown_id: self.unknown_id.load(Relaxed),
            bad_signature: self.bad_signature.load(Relaxed),
            undecodable: self.undecodable.load(Relaxed),
            other_system: self.other_system.load(Relaxed),
            other_component: self.other_component.load(Relaxed),
            unbound: self.unbound.load(Relaxed),
            other_autopilots: self.other_autopilots.load(Relaxed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_and_ignored_frames_add_up() {
        let c = LinkCounters::default();
        let f = FrameCounters {
            frames: 3,
            skipped_bytes: 10,
            crc_failed: 1,
            unknown_id: 2,
            bad_signature: 4,
            undecodable: 5,
        };
        c.add_framing(&f);
        c.add_framing(&f);
        c.ignored(true);
        c.ignored(false);
        c.ignored(false);
        c.unbound();
        c.other_autopilot();
        c.other_autopilot();
        let s = c.read();
        assert_eq!(
            s,
            LinkStats {
                frames: 6,
                skipped_bytes: 20,
                crc_failed: 2,
                unknown_id: 4,
                bad_signature: 8,
                undecodable: 10,
                other_system: 1,
                other_component: 2,
                unbound: 1,
                other_autopilots: 2,
            }
        );
        assert_eq!(s.rejected(), 24);
    }
}
