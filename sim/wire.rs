//! Byte-exact emitters for the real wire formats the simulated sensors speak.
//!
//! Every function returns the bytes a device would send for one report,
//! line end included. Formats follow `docs/sensors.md`:
//! * Water Linked `wrz` (CRC-8 poly 0x07, init 0, lower-case hex);
//! * Teledyne RDI PD6 (`:SA`, `:TS`, `:BI`, `:BS`, `:BD`, no checksum, `\r\n`);
//! * NMEA 0183 `$HEHDT`, `$HETHS`, `$GNGGA` (XOR checksum, upper-case hex, `\r\n`).

mod fmt;

use fmt::{push_fixed, push_hex2, push_u64};

/// CRC-8, polynomial 0x07, init 0x00, no reflection, no final xor
/// (the Water Linked checksum; check value of "123456789" is 0xF4).
pub fn crc8_wl(bytes: &[u8]) -> u8 {
    bytes
        .iter()
        .fold(0u8, |crc, &b| CRC8_TABLE[usize::from(crc ^ b)])
}

/// [`crc8_wl`] one byte at a time: the bitwise loop, tabulated.
const CRC8_TABLE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
            bit += 1;
        }
        t[i] = crc;
        i += 1;
    }
    t
};

/// NMEA 0183 checksum: XOR of every byte between `$` and `*`.
pub fn nmea_checksum(body: &[u8]) -> u8 {
    body.iter().fold(0u8, |a, &b| a ^ b)
}

/// Wrap a Water Linked report body (`wrz,...`, no `*`) with its checksum and `\n`.
pub fn wl_line(body: &str) -> Vec<u8> {
    let mut out = body.as_bytes().to_vec();
    finish_wl(&mut out);
    out
}

/// Append `*xx\n` (the CRC-8 of everything so far) to a Water Linked body.
fn finish_wl(out: &mut Vec<u8>) {
    let crc = crc8_wl(out);
    out.push(b'*');
    push_hex2(out, crc, false);
    out.push(b'\n');
}

/// Wrap an NMEA body (between `$` and `*`) into a full sentence with `\r\n`.
pub fn nmea_line(body: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 6);
    out.push(b'$');
    out.extend_from_slice(body.as_bytes());
    finish_nmea(&mut out);
    out
}

/// Append `*XX\r\n` (the XOR of everything after the leading `$`).
fn finish_nmea(out: &mut Vec<u8>) {
    let cs = nmea_checksum(out.get(1..).unwrap_or(&[]));
    out.push(b'*');
    push_hex2(out, cs, true);
    out.extend_from_slice(b"\r\n");
}

/// One Water Linked velocity report (`wrz`, protocol ≥ 2.3).
#[derive(Debug, Clone, PartialEq)]
pub struct WrzReport {
    /// Velocity, DVL frame x fwd, y right, z down (m/s).
    pub velocity_frd_m_s: [f64; 3],
    pub valid: bool,
    /// Altitude above the seabed (m); −1 when unknown.
    pub altitude_m: f64,
    pub fom_m_s: f64,
    /// Row-major 3×3 covariance (m²/s²).
    pub covariance: [f64; 9],
    pub time_of_validity_unix_us: u64,
    pub time_of_transmission_unix_us: u64,
    /// Milliseconds since the previous report.
    pub time_since_last_ms: f64,
    pub status: u8,
}

/// Format a number like C's `%g` with 6 significant digits is too loose for
/// the covariance; Water Linked prints short forms (`1e-07`, `0`, `1.4`).
fn push_cov(out: &mut Vec<u8>, x: f64) {
    if x == 0.0 {
        out.push(b'0');
        return;
    }
    let a = x.abs();
    if (1e-4..1e5).contains(&a) {
        // `{x:.6}` without its trailing zeros and point.
        let start = out.len();
        push_fixed(out, x, 6);
        let digits = &out[start..];
        let keep = digits.len() - digits.iter().rev().take_while(|&&b| b == b'0').count();
        let keep = if digits[..keep].ends_with(b".") {
            keep - 1
        } else {
            keep
        };
        out.truncate(start + keep);
    } else {
        // C-style exponent with at least two digits: 1e-07, 1e+09.
        let s = format!("{x:.3e}");
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mant = mant.trim_end_matches('0').trim_end_matches('.');
        let exp: i32 = exp.parse().unwrap_or(0);
        let sign = if exp < 0 { '-' } else { '+' };
        out.extend_from_slice(format!("{mant}e{sign}{:02}", exp.abs()).as_bytes());
    }
}

/// The `wrz` line for one report.
pub fn wrz(r: &WrzReport) -> Vec<u8> {
    let mut out = Vec::with_capacity(160);
    out.extend_from_slice(b"wrz");
    for v in r.velocity_frd_m_s {
        out.push(b',');
        push_fixed(&mut out, v, 3);
    }
    out.extend_from_slice(if r.valid { b",y," } else { b",n," });
    push_fixed(&mut out, r.altitude_m, 2);
    out.push(b',');
    push_fixed(&mut out, r.fom_m_s, 3);
    for (i, &c) in r.covariance.iter().enumerate() {
        out.push(if i == 0 { b',' } else { b';' });
        push_cov(&mut out, c);
    }
    out.push(b',');
    push_u64(&mut out, r.time_of_validity_unix_us);
    out.push(b',');
    push_u64(&mut out, r.time_of_transmission_unix_us);
    out.push(b',');
    push_fixed(&mut out, r.time_since_last_ms, 2);
    out.push(b',');
    push_u64(&mut out, u64::from(r.status));
    finish_wl(&mut out);
    out
}

/// One PD6 ensemble's worth of content.
#[derive(Debug, Clone, PartialEq)]
pub struct Pd6Report {
    /// Velocity FRD (m/s); `None` when bottom lock is lost.
    pub velocity_frd_m_s: Option<[f64; 3]>,
    pub heading_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    /// Transducer depth (m).
    pub depth_m: f64,
    /// Range to the bottom (m), 0 when unknown.
    pub range_m: f64,
    /// Seconds since the last good bottom track.
    pub seconds_since_good: f64,
    /// UTC as (year, month, day, hour, minute, second, hundredths).
    pub utc: (u32, u32, u32, u32, u32, u32, u32),
}

fn pd6_vel(v_mm_s: Option<i32>) -> String {
    match v_mm_s {
        Some(v) => format!("{:>6}", format!("{:+}", v.clamp(-32767, 32767))),
        None => "-32768".to_string(),
    }
}

/// The PD6 lines of one ensemble: `:SA`, `:TS`, `:BI`, `:BS`, `:BD`.
/// Ship frame `:BS` is T = starboard, L = forward, N = up (mm/s); the
/// instrument frame `:BI` is emitted for an instrument aligned with the ship
/// (X = starboard, Y = forward, Z = up, error velocity 0).
pub fn pd6(r: &Pd6Report) -> Vec<u8> {
    let (yy, mo, dd, hh, mi, ss, cs) = r.utc;
    let mut s = String::new();
    s.push_str(&format!(
        ":SA,{:+06.2},{:+06.2},{:06.2}\r\n",
        r.pitch_deg, r.roll_deg, r.heading_deg
    ));
    s.push_str(&format!(
        ":TS,{:02}{:02}{:02}{:02}{:02}{:02}{:02},35.0,+10.0,{:6.1},1500.0,  0\r\n",
        yy % 100,
        mo,
        dd,
        hh,
        mi,
        ss,
        cs,
        r.depth_m
    ));
    let mm = r.velocity_frd_m_s.map(|v| {
        [
            (v[1] * 1000.0).round() as i32,
            (v[0] * 1000.0).round() as i32,
            (-v[2] * 1000.0).round() as i32,
        ]
    });
    let flag = if mm.is_some() { 'A' } else { 'V' };
    let t = pd6_vel(mm.map(|m| m[0]));
    let l = pd6_vel(mm.map(|m| m[1]));
    let n = pd6_vel(mm.map(|m| m[2]));
    let e = pd6_vel(mm.map(|_| 0));
    s.push_str(&format!(":BI,{t},{l},{n},{e},{flag}\r\n"));
    s.push_str(&format!(":BS,{t},{l},{n},{flag}\r\n"));
    s.push_str(&format!(
        ":BD,{:>10},{:>10},{:>10},{:7.2},{:6.2}\r\n",
        "+0.00", "+0.00", "+0.00", r.range_m, r.seconds_since_good
    ));
    s.into_bytes()
}

/// Round to 1/`scale` degree, then wrap to [0, 360): a device prints 0.00, never 360.00.
fn wrap_rounded(heading_deg: f64, scale: f64) -> f64 {
    let r = (heading_deg.rem_euclid(360.0) * scale).round() / scale;
    if r >= 360.0 {
        0.0
    } else {
        r
    }
}

/// `$` + talker + sentence + `,` + heading with `decimals`, `,` + `tail`.
fn heading_sentence(talker: &str, id: &[u8], h: f64, decimals: usize, tail: char) -> Vec<u8> {
    let mut out = Vec::with_capacity(32);
    out.push(b'$');
    out.extend_from_slice(talker.as_bytes());
    out.extend_from_slice(id);
    push_fixed(&mut out, h, decimals);
    out.push(b',');
    let mut utf8 = [0u8; 4];
    out.extend_from_slice(tail.encode_utf8(&mut utf8).as_bytes());
    finish_nmea(&mut out);
    out
}

/// `$--HDT,deg,T` (talker e.g. `HE`).
pub fn hdt(talker: &str, heading_deg: f64) -> Vec<u8> {
    let h = wrap_rounded(heading_deg, 1000.0);
    heading_sentence(talker, b"HDT,", h, 3, 'T')
}

/// `$--THS,deg,mode` (mode `A` autonomous, `V` invalid, `S` simulator, …).
pub fn ths(talker: &str, heading_deg: f64, mode: char) -> Vec<u8> {
    let h = wrap_rounded(heading_deg, 100.0);
    heading_sentence(talker, b"THS,", h, 2, mode)
}

/// `$PASHR,hhmmss.sss,heading,T,roll,pitch,heave,roll_sd,pitch_sd,heading_sd,gnss_quality,imu_status`
/// (docs: /work/shared sensors.md; the form of the verified vector
/// `$PASHR,085335.000,224.19,T,-01.26,+00.83,+00.00,0.101,0.113,0.267,1,0*06`).
/// Roll and pitch rounded to 0.01°, signed and zero-padded like the vector.
pub fn pashr(utc_s_of_day: f64, heading_deg: f64, roll_deg: f64, pitch_deg: f64) -> Vec<u8> {
    let h = wrap_rounded(heading_deg, 100.0);
    let sod = utc_s_of_day.rem_euclid(86_400.0);
    let (hh, mm) = ((sod / 3600.0) as u32, ((sod % 3600.0) / 60.0) as u32);
    let ss = sod % 60.0;
    let signed = |v: f64| {
        let r = (v * 100.0).round() / 100.0;
        let sign = if r < 0.0 { '-' } else { '+' };
        format!("{sign}{:05.2}", r.abs())
    };
    nmea_line(&format!(
        "PASHR,{hh:02}{mm:02}{ss:06.3},{h:.2},T,{},{},+00.00,0.020,0.020,0.050,1,0",
        signed(roll_deg),
        signed(pitch_deg)
    ))
}

/// One GGA fix.
#[derive(Debug, Clone, PartialEq)]
pub struct GgaReport {
    /// UTC time of day (s).
    pub utc_s_of_day: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// 0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float.
    pub quality: u8,
    pub satellites: u8,
    pub hdop: f64,
    pub alt_m: f64,
    pub geoid_sep_m: f64,
}

/// `$GNGGA` (talker configurable).
pub fn gga(talker: &str, r: &GgaReport) -> Vec<u8> {
    let t = r.utc_s_of_day.rem_euclid(86_400.0);
    let hh = (t / 3600.0).floor();
    let mm = ((t - hh * 3600.0) / 60.0).floor();
    let ss = t - hh * 3600.0 - mm * 60.0;
    let lat = r.lat_deg.abs();
    let lat_d = lat.floor();
    let lat_m = (lat - lat_d) * 60.0;
    let lon = r.lon_deg.abs();
    let lon_d = lon.floor();
    let lon_m = (lon - lon_d) * 60.0;
    let body = if r.quality == 0 {
        format!(
            "{talker}GGA,{:02}{:02}{:05.2},,,,,0,{:02},,,,,,,",
            hh as u32, mm as u32, ss, r.satellites
        )
    } else {
        format!(
            "{talker}GGA,{:02}{:02}{:05.2},{:02}{:08.5},{},{:03}{:08.5},{},{},{:02},{:.2},{:.1},M,{:.1},M,,",
            hh as u32,
            mm as u32,
            ss,
            lat_d as u32,
            lat_m,
            if r.lat_deg >= 0.0 { 'N' } else { 'S' },
            lon_d as u32,
            lon_m,
            if r.lon_deg >= 0.0 { 'E' } else { 'W' },
            r.quality,
            r.satellites,
            r.hdop,
            r.alt_m,
            r.geoid_sep_m
        )
    };
    nmea_line(&body)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: Vec<u8>) -> String {
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn crc8_check_value() {
        assert_eq!(crc8_wl(b"123456789"), 0xF4);
    }

    #[test]
    fn crc8_reproduces_verified_vectors() {
        for line in [
            "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50",
            "wru,0,0.070,1.10,-40,-95*9c",
            "wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2",
            "wrx,1164.94,0.000,0.000,0.000,2.707,-1.00,n,1*39",
            "wcv*fe",
            "wcp,3*74",
        ] {
            let (body, cs) = line.split_once('*').unwrap();
            assert_eq!(format!("{:02x}", crc8_wl(body.as_bytes())), cs, "{line}");
        }
    }

    #[test]
    fn wrz_reproduces_the_verified_vector() {
        let r = WrzReport {
            velocity_frd_m_s: [0.12, -0.4, 2.0],
            valid: true,
            altitude_m: 1.3,
            fom_m_s: 1.855,
            covariance: [1e-7, 0.0, 1.4, 0.0, 1.2, 0.0, 0.2, 0.0, 1e9],
            time_of_validity_unix_us: 7,
            time_of_transmission_unix_us: 14,
            time_since_last_ms: 123.0,
            status: 1,
        };
        assert_eq!(
            s(wrz(&r)),
            "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50\n"
        );
    }

    #[test]
    fn nmea_reproduces_verified_vectors() {
        assert_eq!(s(hdt("HE", 116.581)), "$HEHDT,116.581,T*25\r\n");
        assert_eq!(s(ths("HE", 191.75, 'A')), "$HETHS,191.75,A*16\r\n");
        assert!(s(ths("HE", 359.998, 'A')).starts_with("$HETHS,0.00,A*"));
        assert!(s(hdt("HE", -0.0001)).starts_with("$HEHDT,0.000,T*"));
        for line in [
            "$GPHDT,274.07,T*03",
            "$GNGGA,001043.00,4404.14036,N,12118.85961,W,1,12,0.98,1113.0,M,-21.3,M,,*47",
            "$HEROT,0.0,A*2B",
        ] {
            let (body, cs) = line[1..].split_once('*').unwrap();
            assert_eq!(format!("{:02X}", nmea_checksum(body.as_bytes())), cs);
        }
    }

    #[test]
    fn pashr_has_the_form_of_the_verified_vector_and_round_trips() {
        let line = s(pashr(
            8.0 * 3600.0 + 53.0 * 60.0 + 35.0,
            224.19,
            -1.26,
            0.83,
        ));
        assert!(
            line.starts_with("$PASHR,085335.000,224.19,T,-01.26,+00.83,+00.00,"),
            "{line}"
        );
        let d = decode(Format::Nmea, line.as_bytes());
        let [Decoded::Heading(h)] = d.as_slice() else {
            panic!("{d:?}")
        };
        assert_eq!(
            (h.heading_deg, h.roll_deg, h.pitch_deg),
            (224.19, Some(-1.26), Some(0.83))
        );
        let d = decode(Format::Nmea, &pashr(0.0, 359.999, -45.678, 20.0));
        let [Decoded::Heading(h)] = d.as_slice() else {
            panic!("{d:?}")
        };
        assert_eq!(
            (h.heading_deg, h.roll_deg, h.pitch_deg),
            (0.0, Some(-45.68), Some(20.0))
        );
    }

    #[test]
    fn gga_reproduces_the_verified_vector() {
        let r = GgaReport {
            utc_s_of_day: 43.0 + 60.0 * 10.0,
            lat_deg: 44.0 + 4.14036 / 60.0,
            lon_deg: -(121.0 + 18.85961 / 60.0),
            quality: 1,
            satellites: 12,
            hdop: 0.98,
            alt_m: 1113.0,
            geoid_sep_m: -21.3,
        };
        assert_eq!(
            s(gga("GN", &r)),
            "$GNGGA,001043.00,4404.14036,N,12118.85961,W,1,12,0.98,1113.0,M,-21.3,M,,*47\r\n"
        );
    }

    #[test]
    fn pd6_fields_are_fixed_width_and_signed() {
        let r = Pd6Report {
            velocity_frd_m_s: Some([0.5, 0.1, 0.02]),
            heading_deg: 12.5,
            pitch_deg: -1.0,
            roll_deg: 0.5,
            depth_m: 3.2,
            range_m: 10.5,
            seconds_since_good: 0.0,
            utc: (2026, 12, 12, 22, 15, 3, 40),
        };
        let out = s(pd6(&r));
        let lines: Vec<&str> = out.split("\r\n").collect();
        assert_eq!(lines[0], ":SA,-01.00,+00.50,012.50");
        assert!(lines[1].starts_with(":TS,26121222150340,"));
        assert_eq!(lines[2], ":BI,  +100,  +500,   -20,    +0,A");
        assert_eq!(lines[3], ":BS,  +100,  +500,   -20,A");
        assert!(lines[4].starts_with(":BD,"));
        let lost = s(pd6(&Pd6Report {
            velocity_frd_m_s: None,
            ..r
        }));
        assert!(lost.contains(":BS,-32768,-32768,-32768,V\r\n"));
    }

    use crate::sample::Input;
    use crate::sensors::{build_decoder, Decoded, DecoderOptions, Format};
    use proptest::prelude::*;

    fn decode(format: Format, bytes: &[u8]) -> Vec<Decoded> {
        let mut d = build_decoder(format, &DecoderOptions::default());
        let mut out = d.push(bytes, 1);
        d.flush(&mut out);
        assert_eq!(d.rejects().total(), 0, "{}", String::from_utf8_lossy(bytes));
        out
    }

    /// The `format!` forms the emitters were written with, kept as the
    /// reference the allocation-free ones must match byte for byte.
    fn reference_cov(x: f64) -> String {
        if x == 0.0 {
            return "0".to_string();
        }
        if (1e-4..1e5).contains(&x.abs()) {
            let s = format!("{x:.6}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            let s = format!("{x:.3e}");
            let (mant, exp) = s.split_once('e').unwrap();
            let mant = mant.trim_end_matches('0').trim_end_matches('.');
            let exp: i32 = exp.parse().unwrap();
            let sign = if exp < 0 { '-' } else { '+' };
            format!("{mant}e{sign}{:02}", exp.abs())
        }
    }

    fn reference_wrz(r: &WrzReport) -> String {
        let cov: Vec<String> = r.covariance.iter().map(|&c| reference_cov(c)).collect();
        let body = format!(
            "wrz,{:.3},{:.3},{:.3},{},{:.2},{:.3},{},{},{},{:.2},{}",
            r.velocity_frd_m_s[0],
            r.velocity_frd_m_s[1],
            r.velocity_frd_m_s[2],
            if r.valid { 'y' } else { 'n' },
            r.altitude_m,
            r.fom_m_s,
            cov.join(";"),
            r.time_of_validity_unix_us,
            r.time_of_transmission_unix_us,
            r.time_since_last_ms,
            r.status
        );
        format!("{body}*{:02x}\n", crc8_wl(body.as_bytes()))
    }

    fn reference_nmea(body: &str) -> String {
        format!("${body}*{:02X}\r\n", nmea_checksum(body.as_bytes()))
    }

    proptest! {
        #[test]
        fn wrz_is_byte_identical_to_its_format_reference(
            v in proptest::array::uniform3(-20.0f64..20.0), valid in any::<bool>(),
            alt in -1.0f64..200.0, fom in 0.0f64..3.0,
            cov in proptest::array::uniform9(prop_oneof![Just(0.0), 1e-9f64..1e6, -1e3f64..1e3]),
            tov in any::<u64>(), tot in any::<u64>(), since in 0.0f64..1e4, status in any::<u8>(),
        ) {
            let r = WrzReport {
                velocity_frd_m_s: v, valid, altitude_m: alt, fom_m_s: fom, covariance: cov,
                time_of_validity_unix_us: tov, time_of_transmission_unix_us: tot,
                time_since_last_ms: since, status,
            };
            prop_assert_eq!(s(wrz(&r)), reference_wrz(&r));
        }

        #[test]
        fn heading_sentences_are_byte_identical_to_their_format_reference(
            h in -720.0f64..720.0, mode in prop_oneof![Just('A'), Just('V'), Just('S')],
        ) {
            let hd = wrap_rounded(h, 1000.0);
            prop_assert_eq!(s(hdt("HE", h)), reference_nmea(&format!("HEHDT,{hd:.3},T")));
            let ht = wrap_rounded(h, 100.0);
            prop_assert_eq!(s(ths("GP", h, mode)), reference_nmea(&format!("GPTHS,{ht:.2},{mode}")));
            prop_assert_eq!(nmea_line("GPTHS,1.00,A"), reference_nmea("GPTHS,1.00,A").into_bytes());
            prop_assert_eq!(wl_line("wcp,3"), b"wcp,3*74\n".to_vec());
        }

        #[test]
        fn crc8_table_is_the_bitwise_crc(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            let mut crc: u8 = 0;
            for &b in &bytes {
                crc ^= b;
                for _ in 0..8 {
                    crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x07 } else { crc << 1 };
                }
            }
            prop_assert_eq!(crc8_wl(&bytes), crc);
        }
    }

    proptest! {
        #[test]
        fn wrz_round_trips_through_the_real_parser(
            vx in -5.0f64..5.0, vy in -5.0f64..5.0, vz in -2.0f64..2.0,
            valid in any::<bool>(), alt in 0.1f64..100.0, fom in 0.001f64..3.0,
            var in 1e-8f64..1e3, tov in 0u64..4_000_000_000_000_000,
        ) {
            let r = WrzReport {
                velocity_frd_m_s: [vx, vy, vz],
                valid,
                altitude_m: alt,
                fom_m_s: fom,
                covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
                time_of_validity_unix_us: tov,
                time_of_transmission_unix_us: tov + 20_000,
                time_since_last_ms: 125.0,
                status: 0,
            };
            let out = decode(Format::WlSerial, &wrz(&r));
            let d = out.iter().find_map(|d| match d { Decoded::Dvl(s) => Some(*s), _ => None }).expect("a DVL sample");
            prop_assert_eq!(d.valid, valid);
            for (a, b) in d.velocity_frd_m_s.iter().zip([vx, vy, vz]) {
                prop_assert!((a - b).abs() <= 0.0005 + 1e-12, "{} vs {}", a, b);
            }
            prop_assert_eq!(d.device_time_of_validity_us, Some(tov));
        }

        #[test]
        fn pd6_round_trips_through_the_real_parser(
            vx in -30.0f64..30.0, vy in -30.0f64..30.0, vz in -5.0f64..5.0, valid in any::<bool>(),
            range in 0.5f64..200.0,
        ) {
            let r = Pd6Report {
                velocity_frd_m_s: valid.then_some([vx, vy, vz]),
                heading_deg: 10.0, pitch_deg: 0.0, roll_deg: 0.0, depth_m: 5.0,
                range_m: range, seconds_since_good: 0.0,
                utc: (2026, 1, 1, 0, 0, 0, 0),
            };
            let out = decode(Format::Pd6, &pd6(&r));
            let d = out.iter().find_map(|d| match d { Decoded::Dvl(s) => Some(*s), _ => None }).expect("a DVL sample");
            prop_assert_eq!(d.valid, valid);
            if valid {
                for (a, b) in d.velocity_frd_m_s.iter().zip([vx, vy, vz]) {
                    prop_assert!((a - b).abs() <= 0.0005 + 1e-12, "{} vs {}", a, b);
                }
            }
        }

        #[test]
        fn heading_sentences_round_trip(h in -720.0f64..720.0, ths_form in any::<bool>()) {
            let bytes = if ths_form { ths("HE", h, 'A') } else { hdt("HE", h) };
            let out = decode(Format::Nmea, &bytes);
            let got = out.iter().find_map(|d| match d { Decoded::Heading(s) => Some(s.heading_deg), _ => None }).expect("a heading");
            prop_assert!((0.0..360.0).contains(&got));
            let err = crate::geo::wrap_180(got - h).abs();
            prop_assert!(err <= 0.005 + 1e-9, "{} vs {}", got, h);
        }

        #[test]
        fn gga_round_trips(lat in -84.0f64..84.0, lon in -179.99f64..179.99, sod in 0.0f64..86_399.0) {
            let r = GgaReport { utc_s_of_day: sod, lat_deg: lat, lon_deg: lon, quality: 1, satellites: 9, hdop: 1.1, alt_m: 0.0, geoid_sep_m: 0.0 };
            let out = decode(Format::Nmea, &gga("GN", &r));
            let g = out.iter().find_map(|d| match d { Decoded::Gps(s) => Some(*s), _ => None }).expect("a fix");
            // 5 decimals of a minute: ≤ 1e-5/60/2 degree.
            prop_assert!((g.lat_deg - lat).abs() < 1e-7 && (g.lon_deg - lon).abs() < 1e-7, "{:?}", g);
            prop_assert_eq!(g.fix_type, 3);
            let _ = Input::Gps(g);
        }
    }
}
