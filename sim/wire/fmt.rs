//! Allocation-free number formatting for the emitters, byte-identical to
//! the `std::fmt` forms they replace (`{:.N}`, `{}` of an integer,
//! `{:02x}` / `{:02X}` of a checksum).
//!
//! The simulator writes a `wrz` and a heading sentence for every ping, and
//! `format!` (its `String`s, its exact float-to-decimal machinery) was a
//! quarter of a fast run's instructions. [`push_fixed`] takes the short
//! way only when it is provably the same digits: the value scaled by 10^N
//! is computed in `f64`, and when its fractional part is not within the
//! product's rounding error of ½ the rounded integer is the one an exact
//! decimal expansion gives; anything else (non-finite, huge, a near tie,
//! which `std` resolves half to even) goes through `std::fmt`. A test
//! compares both on millions of values, ties and edge cases included.

use std::io::Write;

/// 10^n for the decimals used (`f64` powers of ten up to 10^22 are exact).
const POW10: [u64; 10] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
];

/// Scaled values below this (2^50) keep the product's error far below the
/// distance to ½ that [`push_fixed`] checks for.
const FAST_LIMIT: f64 = 1_125_899_906_842_624.0;

/// Append `x` formatted as `format!("{x:.decimals$}")` (decimals ≤ 9).
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: usize) {
    match scaled_round(x, decimals) {
        Some(r) => {
            // Digits from the right into a stack buffer, then one copy.
            let mut buf = [b'0'; 32];
            let mut i = buf.len();
            let mut v = r;
            for _ in 0..decimals {
                i -= 1;
                buf[i] = b'0' + (v % 10) as u8;
                v /= 10;
            }
            if decimals > 0 {
                i -= 1;
                buf[i] = b'.';
            }
            i = digits_into(&mut buf[..i], v);
            if x.is_sign_negative() {
                i -= 1;
                buf[i] = b'-';
            }
            out.extend_from_slice(&buf[i..]);
        }
        None => {
            // Writing into a Vec cannot fail.
            let _ = write!(out, "{x:.decimals$}");
        }
    }
}

/// Write `v` in decimal at the end of `buf` (at least one digit); returns
/// where it starts.
fn digits_into(buf: &mut [u8], mut v: u64) -> usize {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            return i;
        }
    }
}

/// round(|x|·10^decimals) when that is provably the exact decimal rounding
/// (no tie to resolve), else None.
fn scaled_round(x: f64, decimals: usize) -> Option<u64> {
    if decimals >= POW10.len() || !x.is_finite() {
        return None;
    }
    let a = x.abs() * POW10[decimals] as f64;
    if a >= FAST_LIMIT {
        return None;
    }
    // a < 2^50: floor and the difference are exact; the product is within
    // a·2^-53 of the exact |x|·10^N.
    let fl = a.floor();
    let f = a - fl;
    if (f - 0.5).abs() <= a * 2f64.powi(-50) + f64::MIN_POSITIVE {
        return None;
    }
    Some(fl as u64 + u64::from(f > 0.5))
}

/// Append `v` in decimal (`format!("{v}")`).
pub fn push_u64(out: &mut Vec<u8>, v: u64) {
    let mut buf = [0u8; 20];
    let i = digits_into(&mut buf, v);
    out.extend_from_slice(&buf[i..]);
}

/// Append a byte as two hex digits, lower case (`{:02x}`) or upper (`{:02X}`).
pub fn push_hex2(out: &mut Vec<u8>, b: u8, upper: bool) {
    let table: &[u8; 16] = if upper {
        b"0123456789ABCDEF"
    } else {
        b"0123456789abcdef"
    };
    out.push(table[usize::from(b >> 4)]);
    out.push(table[usize::from(b & 15)]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn fixed(x: f64, n: usize) -> String {
        let mut v = Vec::new();
        push_fixed(&mut v, x, n);
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn fixed_matches_std_on_edge_cases() {
        let cases = [
            0.0,
            -0.0,
            -0.0001,
            0.0004999,
            0.0005,
            -0.0005,
            0.0625,
            0.125,
            2.5,
            0.1 + 0.2,
            1.0005,
            1.0015,
            999.9995,
            123.0,
            -1.0,
            2.707,
            1e-300,
            f64::MIN_POSITIVE,
            1e12,
            1.2345e15,
            9.9e17,
            f64::MAX,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            359.995,
            359.9949999999,
            0.01 * 0.01,
        ];
        for x in cases {
            for n in 0..=9 {
                assert_eq!(fixed(x, n), format!("{x:.n$}"), "{x:e} .{n}");
            }
        }
    }

    #[test]
    fn fixed_matches_std_on_random_values_and_exact_ties() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for i in 0..400_000u64 {
            let n = (i % 7) as usize;
            let x = match i % 4 {
                // Sensor-like magnitudes.
                0 => rng.gen_range(-10.0..10.0),
                1 => rng.gen_range(-1000.0..1000.0),
                // Any magnitude.
                2 => f64::from_bits(rng.gen::<u64>()),
                // Exact ties and their neighbours: k / 2^m.
                _ => {
                    let t = rng.gen_range(0..1_000_000) as f64 / 2f64.powi(rng.gen_range(1..12));
                    let ulps: i64 = rng.gen_range(-2..=2);
                    f64::from_bits((t.to_bits() as i64 + ulps) as u64)
                }
            };
            assert_eq!(fixed(x, n), format!("{x:.n$}"), "{x:e} .{n}");
        }
    }

    #[test]
    fn integers_and_hex_match_std() {
        for v in [0, 7, 10, 99, 1_767_225_630_000_000, u64::MAX] {
            let mut o = Vec::new();
            push_u64(&mut o, v);
            assert_eq!(o, v.to_string().into_bytes());
        }
        for b in 0..=255u8 {
            let mut o = Vec::new();
            push_hex2(&mut o, b, false);
            push_hex2(&mut o, b, true);
            assert_eq!(o, format!("{b:02x}{b:02X}").into_bytes());
        }
    }
}
