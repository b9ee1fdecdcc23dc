//! Property tests over all decoders: arbitrary bytes never panic and keep
//! memory bounded; valid sentences decode the same however they are split,
//! merged or interleaved with garbage lines; generated values round-trip.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed by axis

use super::nmea::{nmea_sentence, NmeaConfig};
use super::rdi::{pd0_checksum, pd6_decoder, Pd0Config, Pd0Decoder};
use super::wl::{self, crc8};
use super::{
    build_decoder, cerulean, nortek, wl_json, AutoDecoder, Decoded, Decoder, DecoderOptions,
    Format, Mounting, MAX_JSON_LINE, MAX_LINE,
};
use crate::sample::DvlSample;
use proptest::prelude::*;

const ALL: [Format; 8] = [
    Format::WlSerial,
    Format::WlJson,
    Format::Pd6,
    Format::Pd0,
    Format::Pnorbt,
    Format::Cerulean,
    Format::Nmea,
    Format::Auto,
];

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 48,
        ..ProptestConfig::default()
    }
}

/// Feed `bytes` in chunks cut at `cuts` (indices, any order), then flush.
fn feed(d: &mut dyn Decoder, bytes: &[u8], cuts: &[usize]) -> Vec<Decoded> {
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
    cuts.sort_unstable();
    let mut out = Vec::new();
    let mut at = 0;
    for c in cuts.into_iter().chain([bytes.len()]) {
        d.push_into(&bytes[at..c], c as u64, &mut out);
        at = c;
    }
    d.flush(&mut out);
    out
}

fn dvls(out: &[Decoded]) -> Vec<DvlSample> {
    out.iter()
        .filter_map(|d| match d {
            Decoded::Dvl(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// A garbage line: random bytes without line ends, then `\n`.
fn garbage_line() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(
        any::<u8>().prop_filter("no line end", |b| *b != b'\n' && *b != b'\r'),
        0..40,
    )
    .prop_map(|mut v| {
        v.push(b'\n');
        v
    })
}

fn velocity() -> impl Strategy<Value = [f64; 3]> {
    [-5.0..5.0f64, -5.0..5.0f64, -2.0..2.0f64]
}

/// A `wrz` line for velocity `v` (3 decimals), valid flag and altitude.
fn wrz(v: [f64; 3], valid: bool, alt: f64) -> String {
    let body = format!(
        "wrz,{:.3},{:.3},{:.3},{},{:.2},0.010,1e-06;0;0;0;1e-06;0;0;0;1e-06,1600000000000000,1600000000100000,100.0,0",
        v[0],
        v[1],
        v[2],
        if valid { 'y' } else { 'n' },
        alt
    );
    format!("{body}*{:02x}\r\n", crc8(body.as_bytes()))
}

fn pd0(v_mm: [i16; 3]) -> Vec<u8> {
    super::rdi::tests::ensemble(2, 0, [v_mm[0], v_mm[1], v_mm[2], 0])
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_bytes_never_panic_and_stay_bounded(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        cuts in proptest::collection::vec(any::<usize>(), 0..8),
    ) {
        for f in ALL {
            let mut d = build_decoder(f, &DecoderOptions::default());
            let out = feed(d.as_mut(), &bytes, &cuts);
            // Random bytes essentially never carry a valid checksum.
            prop_assert!(out.len() <= bytes.len());
        }
        let mut d = wl::decoder();
        for chunk in bytes.chunks(97) {
            d.push(chunk, 0);
            prop_assert!(d.buffered() <= MAX_LINE);
        }
        let mut j = wl_json::decoder();
        j.push(&bytes, 0);
        prop_assert!(j.buffered() <= MAX_JSON_LINE);
        let mut p = Pd0Decoder::new(Pd0Config::default());
        p.push(&bytes, 0);
        prop_assert!(p.buffered() <= 65_537);
    }

    #[test]
    fn endless_line_is_one_overlong_reject(len in 513usize..5000, chunk in 1usize..700) {
        let bytes = vec![b'w'; len];
        let mut d = wl::decoder();
        for c in bytes.chunks(chunk) {
            d.push(c, 0);
            prop_assert!(d.buffered() <= MAX_LINE);
        }
        let out = d.push(b"\n", 0);
        prop_assert!(out.is_empty());
        prop_assert_eq!(d.rejects().overlong, 1);
    }

    #[test]
    fn wl_serial_roundtrip_split_merged_garbled(
        items in proptest::collection::vec((velocity(), any::<bool>(), 0.1..50.0f64, garbage_line()), 1..12),
        cuts in proptest::collection::vec(any::<usize>(), 0..10),
    ) {
        let mut stream = Vec::new();
        for (v, valid, alt, g) in &items {
            stream.extend(g);
            stream.extend(wrz(*v, *valid, *alt).as_bytes());
        }
        for f in [Format::WlSerial, Format::Auto] {
            let mut d = build_decoder(f, &DecoderOptions::default());
            let got = dvls(&feed(d.as_mut(), &stream, &cuts));
            prop_assert_eq!(got.len(), items.len());
            for (s, (v, valid, alt, _)) in got.iter().zip(&items) {
                for k in 0..3 {
                    prop_assert!(close(s.velocity_frd_m_s[k], v[k], 0.0006));
                }
                prop_assert_eq!(s.valid, *valid);
                prop_assert!(close(s.altitude_m.unwrap(), *alt, 0.006));
            }
        }
    }

    #[test]
    fn nmea_heading_roundtrip_with_garbage(
        items in proptest::collection::vec((0.0..359.99f64, 0u8..3, garbage_line()), 1..12),
        cuts in proptest::collection::vec(any::<usize>(), 0..10),
    ) {
        let mut stream = Vec::new();
        for (h, kind, g) in &items {
            stream.extend(g);
            let s = match kind {
                0 => nmea_sentence(&format!("HEHDT,{h:.3},T")),
                1 => nmea_sentence(&format!("HETHS,{h:.3},A")),
                _ => nmea_sentence(&format!("PASHR,085335.000,{h:.3},T,-01.26,+00.83,+00.00,0.1,0.1,0.2,1,0")),
            };
            stream.extend(s.as_bytes());
        }
        let mut d = build_decoder(Format::Nmea, &DecoderOptions::default());
        let out = feed(d.as_mut(), &stream, &cuts);
        let hs: Vec<f64> = out.iter().filter_map(|d| match d {
            Decoded::Heading(h) => Some(h.heading_deg),
            _ => None,
        }).collect();
        prop_assert_eq!(hs.len(), items.len());
        for (got, (want, _, _)) in hs.iter().zip(&items) {
            prop_assert!(close(*got, *want, 0.0006) || close((*got - *want).abs(), 360.0, 0.0006));
        }
    }

    #[test]
    fn pd0_roundtrip_with_garbage_between_ensembles(
        items in proptest::collection::vec(([-3000i16..3000, -3000i16..3000, -3000i16..3000], proptest::collection::vec(any::<u8>(), 0..60)), 1..8),
        cuts in proptest::collection::vec(any::<usize>(), 0..10),
    ) {
        let mut stream = Vec::new();
        for (v, g) in &items {
            stream.extend(g);
            stream.extend(pd0(*v));
        }
        for f in [Format::Pd0, Format::Auto] {
            let mut d = build_decoder(f, &DecoderOptions::default());
            let got = dvls(&feed(d.as_mut(), &stream, &cuts));
            prop_assert_eq!(got.len(), items.len(), "{:?}", d.rejects());
            for (s, (v, _)) in got.iter().zip(&items) {
                // seabed motion (stbd, fwd, up) negated into FRD
                let want = [-f64::from(v[1]) / 1000.0, -f64::from(v[0]) / 1000.0, f64::from(v[2]) / 1000.0];
                for k in 0..3 {
                    prop_assert!(close(s.velocity_frd_m_s[k], want[k], 1e-12));
                }
            }
        }
    }

    #[test]
    fn pd0_single_bit_flip_is_rejected(v in [-3000i16..3000, -3000i16..3000, -3000i16..3000], bit in 0usize..8, at in 4usize..200) {
        let mut e = pd0(v);
        let at = at % (e.len() - 2);
        e[at] ^= 1 << bit;
        // A flipped bit changes the byte sum: never accepted.
        prop_assume!(pd0_checksum(&e[..e.len() - 2]) != u16::from_le_bytes([e[e.len() - 2], e[e.len() - 1]]));
        let mut d = Pd0Decoder::new(Pd0Config::default());
        let mut out = d.push(&e, 0);
        d.flush(&mut out);
        prop_assert!(dvls(&out).is_empty());
    }

    #[test]
    fn pd6_nortek_cerulean_roundtrip(
        v in [-3000i32..3000, -3000i32..3000, -3000i32..3000],
        cuts in proptest::collection::vec(any::<usize>(), 0..6),
    ) {
        let pd6 = format!(":BS,{:+6},{:+6},{:+6},A\r\n:BD,+0.00,+0.00,+0.00,5.00,0.00\r\n", v[0], v[1], v[2]);
        let got = dvls(&feed(&mut pd6_decoder(), pd6.as_bytes(), &cuts));
        prop_assert_eq!(got.len(), 1);
        // T stbd, L fwd, N up -> FRD (L, T, -N)
        let want = [f64::from(v[1]) / 1000.0, f64::from(v[0]) / 1000.0, -f64::from(v[2]) / 1000.0];
        for k in 0..3 {
            prop_assert!(close(got[0].velocity_frd_m_s[k], want[k], 1e-12));
        }
        let mv = [f64::from(v[0]) / 1e4, f64::from(v[1]) / 1e4, f64::from(v[2]) / 1e4];
        let nortek_line = nmea_sentence(&format!("PNORBT7,1452244916.7508,1.234,-1.234,{:.4},{:.4},{:.4},0.01,10,10,10,10", mv[0], mv[1], mv[2]));
        let got = dvls(&feed(&mut nortek::decoder(), nortek_line.as_bytes(), &cuts));
        prop_assert_eq!(got.len(), 1);
        for k in 0..3 {
            prop_assert!(close(got[0].velocity_frd_m_s[k], mv[k], 1e-9));
        }
        let cer = nmea_sentence(&format!("DVPDL,1000,100000,0,0,0,{:.4},{:.4},{:.4},50", mv[0], mv[1], mv[2]));
        let got = dvls(&feed(&mut cerulean::decoder(), cer.as_bytes(), &cuts));
        prop_assert_eq!(got.len(), 1);
        for k in 0..3 {
            prop_assert!(close(got[0].velocity_frd_m_s[k], mv[k] * 10.0, 1e-9));
        }
    }

    #[test]
    fn mounting_preserves_speed_and_inverts(yaw in -720.0..720.0f64, v in velocity(), signs in [prop_oneof![Just(1i8), Just(-1i8)], prop_oneof![Just(1i8), Just(-1i8)], prop_oneof![Just(1i8), Just(-1i8)]]) {
        let m = Mounting::new(yaw, signs).unwrap();
        let r = m.apply_vector(v);
        let n = |x: [f64; 3]| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        prop_assert!(close(n(r), n(v), 1e-9));
        // Undo: rotate back by −yaw, then the same signs.
        let back = Mounting::new(-yaw, [1, 1, 1]).unwrap().apply_vector(r);
        let back = Mounting::new(0.0, signs).unwrap().apply_vector(back);
        for k in 0..3 {
            prop_assert!(close(back[k], v[k], 1e-9));
        }
    }
}

#[test]
fn auto_over_mixed_ascii_formats() {
    let mut stream = String::new();
    stream.push_str(&wrz([0.1, 0.2, 0.3], true, 2.0));
    stream.push_str("$HEHDT,116.581,T*25\r\n");
    stream.push_str(":BS,  +100,  +500,   -20,A\r\n");
    let mut d = AutoDecoder::new(NmeaConfig::default(), Pd0Config::default());
    let out = feed(&mut d, stream.as_bytes(), &[5, 50, 120]);
    assert_eq!(dvls(&out).len(), 2);
    assert!(out.iter().any(|x| matches!(x, Decoded::Heading(_))));
}

// ---------------------------------------------------------------------------
// Line noise: junk without a line break before a sentence (the
// resynchronisation rule of `line.rs`), and single-bit corruption.

/// Random bytes without a line end, salted with start characters and
/// sentence fragments of every family (so that junk start candidates are
/// common), up to ~2 KB: longer than a line's cap.
fn junk() -> impl Strategy<Value = Vec<u8>> {
    let fragments: Vec<&'static [u8]> = vec![
        b"$",
        b"wr",
        b":BS,",
        b"{",
        b"*",
        b",",
        b"$HEHDT,",
        b"wrz,",
        b"*5",
        b":BD,  +0,",
        b"$PNORBT7,",
        b"$DVPDL,",
        b"wra,",
        b" ",
    ];
    let piece = prop_oneof![
        12 => any::<u8>()
            .prop_filter("no line end", |b| *b != b'\n' && *b != b'\r')
            .prop_map(|b| vec![b]),
        1 => proptest::sample::select(fragments).prop_map(|s| s.to_vec()),
    ];
    proptest::collection::vec(piece, 0..1600).prop_map(|v| v.concat())
}

/// Feed `bytes` cut at `cuts`, every push at the same time, then flush.
fn feed_same_time(d: &mut dyn Decoder, bytes: &[u8], cuts: &[usize]) -> Vec<Decoded> {
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
    cuts.sort_unstable();
    let mut out = Vec::new();
    let mut at = 0;
    for c in cuts.into_iter().chain([bytes.len()]) {
        d.push_into(&bytes[at..c], 5, &mut out);
        at = c;
    }
    d.flush(&mut out);
    out
}

fn decode_alone(format: Format, bytes: &[u8]) -> Vec<Decoded> {
    let mut d = build_decoder(format, &DecoderOptions::default());
    feed_same_time(d.as_mut(), bytes, &[])
}

/// `junk` then `sentence` (which ends in its line end) on one line decodes
/// exactly as `sentence` alone; the junk is counted, nothing rejected.
fn assert_resyncs(
    format: Format,
    sentence: &[u8],
    junk: &[u8],
    cuts: &[usize],
) -> Result<(), TestCaseError> {
    let want = decode_alone(format, sentence);
    prop_assert!(!want.is_empty(), "{}", String::from_utf8_lossy(sentence));
    let mut stream = junk.to_vec();
    stream.extend(sentence);
    let mut d = build_decoder(format, &DecoderOptions::default());
    let got = feed_same_time(d.as_mut(), &stream, cuts);
    prop_assert_eq!(&got, &want, "{:?}", format);
    let r = d.rejects();
    prop_assert_eq!(r.total(), 0, "{:?}", r);
    prop_assert_eq!(r.junk_bytes, junk.len() as u64);
    prop_assert_eq!(r.resyncs, u64::from(!junk.is_empty()));
    Ok(())
}

/// Flip `bit` of byte `at` of `sentence` (line end excluded, added after).
/// Checksummed formats: never accepted, except a letter's case flipped in
/// the hex checksum (either case is accepted), which decodes identically.
fn assert_flip_rejected(
    format: Format,
    sentence: &[u8],
    at: usize,
    bit: u8,
) -> Result<(), TestCaseError> {
    let want = decode_alone(format, &[sentence, b"\r\n"].concat());
    prop_assert!(!want.is_empty());
    let at = at % sentence.len();
    let mut bad = sentence.to_vec();
    bad[at] ^= 1 << bit;
    bad.extend(b"\r\n");
    let got = decode_alone(format, &bad);
    if !got.is_empty() {
        let star = sentence.iter().rposition(|b| *b == b'*').unwrap();
        let case_of_a_checksum_letter = at > star
            && bit == 5
            && sentence[at].is_ascii_hexdigit()
            && sentence[at].is_ascii_alphabetic();
        prop_assert!(
            case_of_a_checksum_letter && got == want,
            "{:?}: flipping bit {} of byte {} ({:?}) was accepted: {:?}",
            format,
            bit,
            at,
            String::from_utf8_lossy(&bad),
            got
        );
    }
    Ok(())
}

fn hdt(h: f64) -> String {
    nmea_sentence(&format!("HEHDT,{h:.3},T"))
}

fn pnorbt7(v: [f64; 3]) -> String {
    nmea_sentence(&format!(
        "PNORBT7,1452244916.7508,1.234,-1.234,{:.4},{:.4},{:.4},0.01,10,10,10,10",
        v[0], v[1], v[2]
    ))
}

fn dvpdl(v: [f64; 3]) -> String {
    nmea_sentence(&format!(
        "DVPDL,1000,100000,0,0,0,{:.4},{:.4},{:.4},50",
        v[0], v[1], v[2]
    ))
}

fn pd6_bs(v: [i32; 3]) -> String {
    format!(":BS,{:+6},{:+6},{:+6},A\r\n", v[0], v[1], v[2])
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn any_junk_prefix_then_a_sentence_decodes_exactly(
        junk in junk(),
        v in velocity(),
        h in 0.0..359.99f64,
        mm in [-3000i32..3000, -3000i32..3000, -3000i32..3000],
        cuts in proptest::collection::vec(any::<usize>(), 0..6),
    ) {
        let bd = ":BD,     +0.00,     +0.00,     +0.00,   5.00,  0.00\r\n";
        let pd6 = format!("{}{bd}", pd6_bs(mm));
        let cases: [(Format, String); 5] = [
            (Format::WlSerial, wrz(v, true, 3.0)),
            (Format::Nmea, hdt(h)),
            (Format::Pd6, pd6.clone()),
            (Format::Pnorbt, pnorbt7(v)),
            (Format::Cerulean, dvpdl(v)),
        ];
        for (format, sentence) in &cases {
            assert_resyncs(*format, sentence.as_bytes(), &junk, &cuts)?;
        }
        // The auto decoder detects each family behind the junk, too.
        for (format, sentence) in cases {
            let mut bytes = junk.clone();
            bytes.extend(sentence.as_bytes());
            prop_assert_eq!(super::detect::detect_format(&bytes), Some(format));
            assert_resyncs(Format::Auto, sentence.as_bytes(), &junk, &cuts)?;
        }
    }

    #[test]
    fn one_flipped_bit_is_never_taken_for_a_sentence(
        v in velocity(),
        h in 0.0..359.99f64,
        at in any::<usize>(),
        bit in 0u8..8,
    ) {
        for (format, sentence) in [
            (Format::WlSerial, wrz(v, true, 3.0)),
            (Format::Nmea, hdt(h)),
            (Format::Nmea, nmea_sentence(&format!("PASHR,085335.000,{h:.3},T,-01.26,+00.83,+00.00,0.1,0.1,0.2,1,0"))),
            (Format::Pnorbt, pnorbt7(v)),
            (Format::Cerulean, dvpdl(v)),
        ] {
            assert_flip_rejected(format, sentence.trim_end().as_bytes(), at, bit)?;
        }
    }

    /// PD6 has no checksum: a flip that turns a digit into another digit
    /// (or a leading space into a leading zero, or the last digit of a
    /// number into a trailing space at the end of the line) leaves a
    /// field-valid line that is accepted with the changed value. Every
    /// other single-bit flip is rejected.
    #[test]
    fn pd6_one_flipped_bit_is_rejected_unless_still_field_valid(
        mm in [-3000i32..3000, -3000i32..3000, -3000i32..3000],
        at in any::<usize>(),
        bit in 0u8..8,
    ) {
        let lines = [
            pd6_bs(mm),
            ":SA, -2.31, +1.45, 123.45\r\n".to_string(),
            ":TS,09010112345678,35.0,+12.5,  10.0,1500.0,  0\r\n".to_string(),
            ":BD,     +0.00,     +0.00,     +0.00,  12.34,  0.00\r\n".to_string(),
            ":BI,    +0,    +0,    +0,-32768,A\r\n".to_string(),
        ];
        for line in lines {
            let sentence = line.trim_end().as_bytes();
            let at = at % sentence.len();
            let mut bad = sentence.to_vec();
            bad[at] ^= 1 << bit;
            bad.extend(b"\r\n");
            // a lone :BD emits nothing: follow each line with a :BS, so that
            // "accepted" is visible as a DVL sample (or an attitude, ...)
            let probe = ":BS,  +100,  +500,   -20,A\r\n";
            let want = decode_alone(Format::Pd6, format!("{line}{probe}").as_bytes());
            let got = decode_alone(Format::Pd6, &[&bad[..], probe.as_bytes()].concat());
            // Rejected: every line the flipped bytes form (a flip to CR/LF
            // splits the line) counts a reject.
            let rejected = {
                let mut d = build_decoder(Format::Pd6, &DecoderOptions::default());
                feed_same_time(d.as_mut(), &bad, &[]);
                let pieces = bad
                    .split(|b| *b == b'\n' || *b == b'\r')
                    .filter(|l| !l.is_empty())
                    .count();
                d.rejects().total() == pieces as u64
            };
            let digit_or_space = |b: u8| b.is_ascii_digit() || b == b' ';
            prop_assert!(
                rejected || (digit_or_space(sentence[at]) && digit_or_space(bad[at])),
                "flipping bit {} of byte {} in {:?} was accepted: {:?} (clean: {:?})",
                bit, at, line, got, want
            );
        }
    }

    #[test]
    fn pd0_junk_of_any_length_before_an_ensemble_is_skipped(
        pieces in proptest::collection::vec(prop_oneof![
            20 => any::<u8>().prop_map(|b| vec![b]),
            1 => Just(vec![0x7F, 0x7F]),
            // a header claiming up to 64 KiB
            1 => (any::<u16>(), 1u8..20).prop_map(|(n, ndt)| {
                let mut h = vec![0x7F, 0x7F];
                h.extend(n.to_le_bytes());
                h.extend([0, ndt, 12, 0]);
                h
            }),
        ], 0..20_000),
        v in [-3000i16..3000, -3000i16..3000, -3000i16..3000],
        cuts in proptest::collection::vec(any::<usize>(), 0..8),
    ) {
        let junk = pieces.concat();
        let e = pd0(v);
        let want = decode_alone(Format::Pd0, &e);
        let mut stream = junk.clone();
        stream.extend(&e);
        for f in [Format::Pd0, Format::Auto] {
            let mut d = build_decoder(f, &DecoderOptions::default());
            let got = feed_same_time(d.as_mut(), &stream, &cuts);
            prop_assert_eq!(&got, &want, "{:?}", f);
            // Junk skipped and counted when the ensemble came. (Not always
            // all of it: among ~1000 junk headers a short one passes PD0's
            // 16-bit byte sum by chance now and then — a well-formed empty
            // ensemble that yields nothing, and resets the count.)
            let r = d.rejects();
            prop_assert!(r.junk_bytes <= junk.len() as u64 && (junk.is_empty() || r.resyncs >= 1), "{:?}", r);
        }
    }
}

#[test]
fn pd0_a_megabyte_of_junk_before_an_ensemble() {
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut stream: Vec<u8> = (0..1 << 20)
        .map(|_| {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng as u8
        })
        .collect();
    let junk = stream.len() as u64;
    stream.extend(pd0([100, -200, 30]));
    let mut d = Pd0Decoder::new(Pd0Config::default());
    let out = feed_same_time(&mut d, &stream, &[4096, 70_000, 500_000]);
    assert_eq!(dvls(&out).len(), 1);
    assert_eq!(d.rejects().junk_bytes, junk);
    assert!(d.buffered() <= 65_537);
}
