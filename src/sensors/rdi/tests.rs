//! Tests of the RDI PD0 and PD6 decoders, and the PD0 ensemble builders
//! (`spec_ensemble`, `ensemble`) other sensor tests reuse.

use super::*;

/// The synthetic ensemble of docs/sensors.md (header + bottom track).
pub(crate) fn spec_ensemble() -> Vec<u8> {
    const HEX: &str = "7F 7F 59 00 00 01 08 00 00 06 01 00 00 00 00 00 00 05 E8 03 00 00 00 00 \
        BA 04 A6 04 B5 04 B0 04 9C FF 0C FE 14 00 03 00 00 00 00 00 00 00 00 00 64 64 64 64";
    let mut e: Vec<u8> = HEX
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect();
    assert_eq!(e.len(), 52);
    e.extend([0u8; 37]);
    e.extend([0x78, 0x09]);
    e
}

/// An ensemble with a fixed leader (coordinate byte), a variable leader
/// (heading) and a bottom track with velocities `v` (mm/s, seabed).
pub(crate) fn ensemble(coord_bits: u8, heading_cdeg: u16, v: [i16; 4]) -> Vec<u8> {
    let fixed_len = 59;
    let var_len = 65;
    let bt_len = 81;
    let hdr = 6 + 2 * 3;
    let n = hdr + fixed_len + var_len + bt_len;
    let mut e = vec![0u8; n];
    e[0] = 0x7F;
    e[1] = 0x7F;
    e[2..4].copy_from_slice(&(n as u16).to_le_bytes());
    e[5] = 3;
    let offs = [hdr, hdr + fixed_len, hdr + fixed_len + var_len];
    for (k, o) in offs.iter().enumerate() {
        e[6 + 2 * k..8 + 2 * k].copy_from_slice(&(*o as u16).to_le_bytes());
    }
    e[offs[0] + 25] = coord_bits << 3;
    e[offs[1]..offs[1] + 2].copy_from_slice(&0x0080u16.to_le_bytes());
    e[offs[1] + 18..offs[1] + 20].copy_from_slice(&heading_cdeg.to_le_bytes());
    e[offs[1] + 14..offs[1] + 16].copy_from_slice(&1500u16.to_le_bytes());
    let b = offs[2];
    e[b..b + 2].copy_from_slice(&0x0600u16.to_le_bytes());
    for i in 0..4 {
        e[b + 16 + 2 * i..b + 18 + 2 * i].copy_from_slice(&1000u16.to_le_bytes());
        e[b + 24 + 2 * i..b + 26 + 2 * i].copy_from_slice(&v[i].to_le_bytes());
    }
    let cs = pd0_checksum(&e);
    e.extend(cs.to_le_bytes());
    e
}

fn dvls(out: &[Decoded]) -> Vec<DvlSample> {
    out.iter()
        .filter_map(|d| match d {
            Decoded::Dvl(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn close(a: [f64; 3], b: [f64; 3]) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-9, "{a:?} != {b:?}");
    }
}

#[test]
fn spec_vector_decodes_to_frd_with_negation() {
    let e = spec_ensemble();
    assert_eq!(pd0_checksum(&e[..0x59]), 0x0978);
    let mut d = Pd0Decoder::new(Pd0Config::default());
    let out = d.push(&e, 77);
    let s = dvls(&out);
    assert_eq!(s.len(), 1, "{:?}", d.rejects());
    close(s[0].velocity_frd_m_s, [0.5, 0.1, 0.02]);
    assert!(s[0].valid);
    assert_eq!(s[0].time_us, 77);
    // ranges 0x4BA.. cm ≈ 12 m
    let alt = s[0].altitude_m.unwrap();
    assert!((alt - (0x4BA + 0x4A6 + 0x4B5 + 0x4B0) as f64 / 400.0).abs() < 1e-9);
}

#[test]
fn garbage_bad_checksum_resync_and_splits() {
    let good = spec_ensemble();
    let mut bad = good.clone();
    bad[30] ^= 0x01;
    let mut stream = vec![0x00, 0x7F, 0x12, 0x7F];
    stream.extend(&bad);
    stream.extend(&good);
    stream.extend([0x7F, 0x7F, 0x03]);
    stream.extend(&good);
    for cut in (0..stream.len()).step_by(7) {
        let mut d = Pd0Decoder::new(Pd0Config::default());
        let mut out = d.push(&stream[..cut], 0);
        out.extend(d.push(&stream[cut..], 1));
        assert_eq!(dvls(&out).len(), 2, "cut {cut}");
        assert!(d.rejects().bad_checksum >= 1);
    }
}

#[test]
fn bogus_length_waits_then_flush_recovers() {
    let mut stream = vec![0x7F, 0x7F, 0xFF, 0xF0, 0x00, 0x01, 0x08, 0x00];
    stream.extend(spec_ensemble());
    let mut d = Pd0Decoder::new(Pd0Config::default());
    let mut out = d.push(&stream, 0);
    assert!(dvls(&out).is_empty()); // trusting N: waits for 61 KB
    d.flush(&mut out);
    assert_eq!(dvls(&out).len(), 1);
}

#[test]
fn rtc_time_of_validity() {
    let mut v = vec![0u8; 65];
    // 2017-01-10 00:10:43.25 in the two-digit clock
    v[4..11].copy_from_slice(&[17, 1, 10, 0, 10, 43, 25]);
    assert_eq!(rtc_unix_us(&v), Some(1_484_007_043_250_000));
    // the Y2K clock wins when set
    v[57..65].copy_from_slice(&[20, 24, 2, 29, 12, 0, 0, 0]);
    assert_eq!(rtc_unix_us(&v), Some(1_709_208_000_000_000));
    v[59] = 13;
    assert_eq!(rtc_unix_us(&v), None);
    assert_eq!(rtc_unix_us(&[0u8; 8]), None);
    assert_eq!(days_from_civil(1970, 1, 1), Some(0));
    assert_eq!(days_from_civil(2024, 2, 29), Some(19_782));
    assert_eq!(days_from_civil(2023, 2, 29), None, "no such day");
}

#[test]
fn coordinate_modes() {
    // Ship coordinates from the fixed leader.
    let mut d = Pd0Decoder::new(Pd0Config::default());
    let s = dvls(&d.push(&ensemble(2, 0, [-100, -500, 20, 0]), 0));
    close(s[0].velocity_frd_m_s, [0.5, 0.1, 0.02]);
    // Earth: seabed moves south (N = −1000) => vehicle moves north at 1 m/s;
    // heading 90° (east) => north is to port.
    let s = dvls(&d.push(&ensemble(3, 9000, [0, -1000, 0, 0]), 0));
    close(s[0].velocity_frd_m_s, [0.0, -1.0, 0.0]);
    // Beam: unsupported, counted.
    let s = dvls(&d.push(&ensemble(0, 0, [1, 2, 3, 4]), 0));
    assert!(s.is_empty());
    assert_eq!(d.rejects().unsupported, 1);
    // Lost bottom: −32768.
    let s = dvls(&d.push(&ensemble(2, 0, [i16::MIN, i16::MIN, i16::MIN, i16::MIN]), 0));
    assert!(!s[0].valid);
    // 3-beam solution: error velocity missing, still valid.
    let s = dvls(&d.push(&ensemble(2, 0, [10, 20, 30, i16::MIN]), 0));
    assert!(s[0].valid);
}

fn pd6(input: &str) -> (Vec<Decoded>, Rejects) {
    let mut d = pd6_decoder();
    let mut out = d.push(input.as_bytes(), 5);
    d.flush(&mut out);
    (out, d.rejects())
}

#[test]
fn pd6_bs_sign_and_bd_altitude() {
    let input = ":SA, -2.31, +1.45, 123.45\r\n\
                 :TS,09010112345678,35.0,+12.5,  10.0,1500.0,  0\r\n\
                 :BI,    +0,    +0,    +0,-32768,A\r\n\
                 :BS,  +100,  +500,   -20,A\r\n\
                 :BE,  +100,  +500,   -20,A\r\n\
                 :BD,     +0.00,     +0.00,     +0.00,  12.34,  0.00\r\n";
    let (out, r) = pd6(input);
    assert_eq!(r.total(), 0, "{r:?}");
    let s = dvls(&out);
    assert_eq!(s.len(), 1);
    // T stbd +100, L fwd +500, N up −20 => FRD (0.5, 0.1, 0.02)
    close(s[0].velocity_frd_m_s, [0.5, 0.1, 0.02]);
    assert_eq!(s[0].altitude_m, Some(12.34));
    assert!(s[0].valid);
    assert!(out.iter().any(|d| matches!(d, Decoded::Other(Report::Attitude { heading_deg: Some(h), .. }) if *h == 123.45)));
}

#[test]
fn pd6_strict_shapes_and_a_rejected_line_changes_nothing() {
    // extra field, exponent, trailing space in a field, lower-case
    // status, short time: all malformed (PD6 has no checksum)
    for bad in [
        ":BS,  +100,  +500,   -20,A,1",
        ":BS,  1e2,  +500,   -20,A",
        ":BS,+100 ,  +500,   -20,A",
        ":BS,  +100,  +500,   -20,a",
        ":TS,0901011234567,35.0,+12.5,  10.0,1500.0,  0",
    ] {
        let (out, r) = pd6(&format!("{bad}\r\n"));
        assert!(out.is_empty(), "{bad}: {out:?}");
        assert_eq!(r.malformed, 1, "{bad}");
    }
    // a malformed :SA between :BS and :BD leaves the :BS waiting
    let (out, r) =
        pd6(":BS,  +100,  +500,   -20,A\r\n:SA,x\r\n:BD,  +0.00,  +0.00,  +0.00,  7.50,  0.00\r\n");
    let s = dvls(&out);
    assert_eq!((s.len(), s[0].altitude_m, r.malformed), (1, Some(7.5), 1));
}

#[test]
fn pd6_invalid_and_unterminated_ensembles() {
    let (out, r) = pd6(":BS,-32768,-32768,-32768,V\r\n:BS,+1,+2,+3,A\r\n:XX,1\r\n:BS,1,2\r\n");
    let s = dvls(&out);
    assert_eq!(s.len(), 2);
    assert!(!s[0].valid);
    assert!(s[1].valid);
    close(s[1].velocity_frd_m_s, [0.002, 0.001, -0.003]);
    assert_eq!((r.unknown_sentence, r.malformed), (1, 1));
}
