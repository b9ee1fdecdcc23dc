//! The framer's unit tests.

use super::*;
use crate::link::dialect::{apm, encode_v2};

fn frame(seq: u8) -> Vec<u8> {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    encode_v2(
        h,
        &AnyMessage::Apm(apm::MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
            time_unix_usec: 1,
            time_boot_ms: seq as u32,
        })),
    )
}

#[test]
fn split_back_to_back_and_junk() {
    let mut fb = FrameBuffer::new();
    let mut all = vec![0x00, 0xFD, 0x01];
    all.extend(frame(1));
    all.extend(frame(2));
    let mut bad = frame(3);
    bad[12] ^= 0x55; // payload corrupted: CRC fails
    all.extend(bad);
    all.extend(frame(4));
    let mut got = Vec::new();
    for chunk in all.chunks(5) {
        got.extend(fb.push(chunk).into_iter().map(|f| f.header.sequence));
    }
    assert_eq!(got, vec![1, 2, 4]);
    assert!(fb.counters.skipped_bytes > 0);
    assert!(fb.counters.crc_failed >= 1, "the corrupted frame");
    assert_eq!(fb.counters.frames, 3);
    assert!(fb.buf.is_empty());
}

#[test]
fn signed_stream_verified_and_a_bad_signature_drops_only_that_frame() {
    use crate::link::dialect::encode_v2_signed;
    use mavlink::{SigningConfig, SigningData};
    let key = [42u8; 32];
    let tx = SigningData::from_config(SigningConfig::new(key, 1, true, false));
    let h = |s| MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: s,
    };
    let m = AnyMessage::Apm(apm::MavMessage::HEARTBEAT(Default::default()));
    let mut bytes = encode_v2_signed(h(1), &m, &tx);
    let mut forged = encode_v2_signed(h(2), &m, &tx);
    let n = forged.len();
    forged[n - 1] ^= 1; // last signature byte: CRC still fine, signature not
    bytes.extend(forged);
    bytes.extend(encode_v2_signed(h(3), &m, &tx));
    bytes.extend(frame(4)); // unsigned
    let rx = std::sync::Arc::new(SigningData::from_config(SigningConfig::new(
        key, 0, true, false,
    )));
    let mut fb = FrameBuffer::with_signing(Some(rx));
    let got: Vec<u8> = fb
        .push(&bytes)
        .into_iter()
        .map(|f| f.header.sequence)
        .collect();
    assert_eq!(got, vec![1, 3]);
    assert_eq!(fb.counters.bad_signature, 2);
}

#[test]
fn x25_is_mavlink_cores_crc() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for len in 0..300 {
        let data: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        let extra: u8 = rng.gen();
        assert_eq!(
            x25_crc(&data, extra),
            mavlink::calculate_crc(&data, extra),
            "{len} bytes, extra {extra}"
        );
    }
    // CRC-16/MCRF4XX's check value (over "123456789", the last byte
    // standing for CRC_EXTRA).
    assert_eq!(x25_crc(b"12345678", b'9'), 0x6F91);
}

#[test]
fn one_byte_at_a_time() {
    let mut fb = FrameBuffer::new();
    let f = frame(9);
    let mut n = 0;
    for b in &f {
        n += fb.push(std::slice::from_ref(b)).len();
    }
    assert_eq!(n, 1);
}

#[test]
fn headers_of_both_versions_and_bad_candidates() {
    let f = frame(7);
    let h = parse_header(&f).unwrap();
    assert_eq!(
        (h.version, h.seq, h.sys_id, h.comp_id, h.msg_id),
        (2, 7, 1, 1, 2)
    );
    assert_eq!(h.frame_len, f.len());
    assert_eq!(check(&h, &f), Crc::Valid);
    let mut bad = f.clone();
    bad[10] ^= 1;
    assert_eq!(check(&h, &bad), Crc::Invalid);
    assert_eq!(parse_header(&f[..5]), Err(FrameProblem::Incomplete(10)));
    assert_eq!(parse_header(&[0x00, 1]), Err(FrameProblem::NoMarker));
    let mut flags = f.clone();
    flags[2] = 0x04;
    assert_eq!(parse_header(&flags), Err(FrameProblem::UnsupportedFlags));
    // MAVLink 1, built by mavlink-core.
    let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
    v1.serialize_message(
        MavHeader {
            system_id: 3,
            component_id: 4,
            sequence: 5,
        },
        &AnyMessage::Apm(apm::MavMessage::HEARTBEAT(Default::default())),
    );
    let v1 = v1.raw_bytes().to_vec();
    let h1 = parse_header(&v1).unwrap();
    assert_eq!((h1.version, h1.seq, h1.sys_id, h1.msg_id), (1, 5, 3, 0));
    assert_eq!(check(&h1, &v1), Crc::Valid);
    let mut fb = FrameBuffer::new();
    let got = fb.push(&v1);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].raw, v1, "the frame as it arrived");
    // An unknown id cannot be checked.
    let mut unknown = f.clone();
    unknown[7] = 0xFF;
    unknown[8] = 0xFF;
    unknown[9] = 0x0F;
    assert_eq!(
        check(&parse_header(&unknown).unwrap(), &unknown),
        Crc::UnknownId
    );
}

/// A RAW_IMU from the autopilot (system 1, component 1), MAVLink 2.
fn raw_imu(seq: u8) -> Vec<u8> {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    let m = apm::RAW_IMU_DATA {
        time_usec: 1_000_000 + seq as u64,
        xacc: 12,
        yacc: -7,
        zacc: -1000,
        xgyro: 3,
        ygyro: 4,
        zgyro: 5,
        xmag: 200,
        ymag: -150,
        zmag: 400,
        id: 0,
        temperature: 2500,
    };
    encode_v2(h, &AnyMessage::Apm(apm::MavMessage::RAW_IMU(m)))
}

fn seqs(frames: &[ReceivedFrame]) -> Vec<u8> {
    frames.iter().map(|f| f.header.sequence).collect()
}

/// Issue 25's case: a stray start marker whose claimed length runs past
/// the end of the datagram must not take the valid frame after it.
#[test]
fn a_stray_marker_in_a_datagram_loses_no_frame_after_it() {
    let cases: [&[u8]; 6] = [
        &[0xFD, 0x40, 0x00],             // claims 76 bytes: past the datagram's end
        &[0xFD, 0xFF, 0x01],             // signed, 255 bytes of payload
        &[0xFE, 0xFF],                   // MAVLink 1, 255 bytes
        &[0xFD, 0x08, 0x00],             // a length that fits
        &[0x00, 0x55, 0xAA, 0x13, 0x37], // junk without a marker
        &[],
    ];
    for (k, prefix) in cases.iter().enumerate() {
        let f = raw_imu(k as u8);
        let mut dgram = prefix.to_vec();
        dgram.extend(&f);
        let mut c = FrameCounters::default();
        let got = frames_in_counted(&dgram, None, &mut c);
        assert_eq!(seqs(&got), vec![k as u8], "prefix {prefix:02X?}");
        assert_eq!(got[0].raw, f, "the frame as it arrived");
        assert_eq!(c.frames, 1);
        assert_eq!(c.skipped_bytes, prefix.len() as u64, "prefix {prefix:02X?}");
        // The same bytes after the frame, and twice around two frames.
        let mut after = f.clone();
        after.extend(*prefix);
        assert_eq!(seqs(&frames_in(&after, None)), vec![k as u8]);
        let mut two = dgram.clone();
        two.extend(*prefix);
        two.extend(raw_imu(100));
        two.extend(*prefix);
        assert_eq!(seqs(&frames_in(&two, None)), vec![k as u8, 100]);
        // Through a datagram framer, one push per datagram: nothing held back.
        let mut fb = FrameBuffer::with_mode(Mode::Datagram, None);
        assert_eq!(seqs(&fb.push(&dgram)), vec![k as u8]);
        assert_eq!(fb.pending(), 0);
        assert_eq!(fb.take_counters(), c);
    }
    // The count: 100 datagrams of `FD 40 00` + RAW_IMU, 100 taken.
    let mut fb = FrameBuffer::with_mode(Mode::Datagram, None);
    let taken: usize = (0..100u8)
        .map(|i| {
            let mut d = vec![0xFD, 0x40, 0x00];
            d.extend(raw_imu(i));
            fb.push(&d).len()
        })
        .sum();
    assert_eq!(taken, 100);
    assert_eq!(fb.counters.skipped_bytes, 300);
}

/// On a stream a stray marker delays the frames behind it by at most its
/// claimed length: once that many bytes are in, its CRC fails and the
/// frame inside comes out.
#[test]
fn a_stray_marker_on_a_stream_delays_by_at_most_its_claimed_length() {
    let f = raw_imu(9);
    let mut fb = FrameBuffer::new();
    let mut bytes = vec![0xFD, 0x40, 0x00];
    bytes.extend(&f);
    let claimed = 10 + 0x40 + 2;
    assert!(bytes.len() < claimed, "the candidate must be incomplete");
    assert!(fb.push(&bytes).is_empty(), "waits for the candidate's rest");
    let missing = claimed - bytes.len();
    for i in 0..missing {
        let got = fb.push(&[0x00]);
        if i + 1 < missing {
            assert!(got.is_empty(), "byte {i}: before the candidate is whole");
        } else {
            assert_eq!(seqs(&got), vec![9], "once the candidate is whole");
        }
    }
    assert_eq!(fb.counters.frames, 1);
    assert_eq!(
        fb.counters.unknown_id + fb.counters.crc_failed,
        1,
        "one false candidate"
    );
    assert_eq!(fb.pending(), 0, "the frame and the zeros consumed");
}

#[test]
fn known_ids_are_the_dialects_and_their_crc_extra() {
    let reckon_ids = dialect_ids_for_test();
    for id in (0..70_000u32).chain(reckon_ids) {
        let by_message = AnyMessage::default_message_from_id(id).is_some();
        assert_eq!(is_known_id(id), by_message, "id {id}");
        if by_message {
            assert_eq!(
                known_extra_crc(id),
                Some(AnyMessage::extra_crc(id)),
                "id {id}"
            );
        }
    }
    assert!(is_known_id(0) && is_known_id(27) && !is_known_id(60_050));
}

fn dialect_ids_for_test() -> Vec<u32> {
    crate::link::dialect::reckon::MavMessage::all_ids().to_vec()
}

mod properties {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed};

    /// A valid frame of kind `k` with sequence `seq`: MAVLink 2 of three
    /// sizes, and MAVLink 1.
    fn valid(k: u8, seq: u8) -> Vec<u8> {
        match k % 4 {
            0 => raw_imu(seq),
            1 => frame(seq),
            2 => test_support::heartbeat(seq),
            _ => {
                let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
                v1.serialize_message(
                    MavHeader {
                        system_id: 1,
                        component_id: 1,
                        sequence: seq,
                    },
                    &AnyMessage::Apm(apm::MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                        time_unix_usec: 7,
                        time_boot_ms: seq as u32,
                    })),
                );
                v1.raw_bytes().to_vec()
            }
        }
    }

    /// Junk: arbitrary bytes, or a stray start marker (either version)
    /// with any length byte, any flags, and a few arbitrary bytes after it.
    fn junk() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..24),
            (
                prop_oneof![Just(STX_V1), Just(STX_V2)],
                any::<u8>(),
                prop_oneof![Just(0u8), Just(1u8), any::<u8>()],
                proptest::collection::vec(any::<u8>(), 0..12),
            )
                .prop_map(|(stx, len, flags, rest)| {
                    let mut j = vec![stx, len, flags];
                    j.extend(rest);
                    j
                }),
        ]
    }

    /// (the valid frames in order, every byte: junk between, before and after them).
    fn stream() -> impl Strategy<Value = (Vec<Vec<u8>>, Vec<u8>)> {
        (
            proptest::collection::vec(
                (any::<u8>(), proptest::collection::vec(junk(), 0..3)),
                0..12,
            ),
            proptest::collection::vec(junk(), 0..3),
        )
            .prop_map(|(items, tail)| {
                let (mut frames, mut bytes) = (Vec::new(), Vec::new());
                for (i, (k, junks)) in items.into_iter().enumerate() {
                    junks.iter().for_each(|j| bytes.extend(j));
                    let f = valid(k, i as u8);
                    bytes.extend(&f);
                    frames.push(f);
                }
                tail.iter().for_each(|j| bytes.extend(j));
                (frames, bytes)
            })
    }

    /// A fixed seed: a false candidate inside junk passes the CRC with a
    /// chance of 2⁻¹⁶ and may then rightly swallow a frame; with a random
    /// seed that would make the test fail once in a while without a fault.
    fn config() -> Config {
        Config {
            cases: 512,
            rng_seed: RngSeed::Fixed(0x2525),
            failure_persistence: None,
            ..Config::default()
        }
    }

    proptest! {
        #![proptest_config(config())]

        /// One datagram holding valid frames and junk anywhere: every
        /// valid frame, in order, as it was.
        #[test]
        fn datagram_yields_every_valid_frame_in_order((frames, bytes) in stream()) {
            let got: Vec<Vec<u8>> = frames_in(&bytes, None).into_iter().map(|f| f.raw).collect();
            prop_assert_eq!(got, frames);
        }

        /// The same bytes as a stream in arbitrary chunks, followed by a
        /// frame's length of the stream going on (zeros): every valid
        /// frame, in order, as it was.
        #[test]
        fn stream_yields_every_valid_frame_in_order(
            (frames, bytes) in stream(),
            cuts in proptest::collection::vec(1usize..90, 1..40),
        ) {
            let mut bytes = bytes;
            bytes.extend(std::iter::repeat_n(0u8, MAX_FRAME_LEN));
            let mut fb = FrameBuffer::new();
            let (mut got, mut at, mut i) = (Vec::new(), 0, 0);
            while at < bytes.len() {
                let n = cuts[i % cuts.len()].min(bytes.len() - at);
                got.extend(fb.push(&bytes[at..at + n]).into_iter().map(|f| f.raw));
                at += n;
                i += 1;
                prop_assert!(fb.pending() < MAX_FRAME_LEN, "held back {}", fb.pending());
            }
            prop_assert_eq!(got, frames);
        }
    }
}
