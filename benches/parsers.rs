//! Parse throughput per protocol, against a baseline in the same run: a
//! plain `memchr` line-split pass over the same bytes (for PD0: a `memmem`
//! scan for the `7F 7F` header), and for the line formats a fuller one that
//! also checks UTF-8 and splits fields. Report figures as ratios to them.
//!
//! The `noisy` group decodes the same reports with 1 KiB of random bytes
//! (no line end) glued before every line (PD0: before every ensemble), as
//! line noise delivers them, against the clean stream in the same run.
//!
//! `cargo bench --bench parsers -- --warm-up-time 1 --measurement-time 2`

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use reckon::sensors::nmea::nmea_sentence;
use reckon::sensors::rdi::pd0_checksum;
use reckon::sensors::wl::crc8;
use reckon::sensors::{build_decoder, Decoded, DecoderOptions, Format};

/// How many bytes of each protocol a measured run decodes.
const TARGET_BYTES: usize = 512 * 1024;
/// As a test (`cargo test`/`cargo nextest run` run each bench once, without
/// `--bench`), the same streams cut to this size: every assertion still
/// runs, on fewer reports, instead of generating 25 MB of junk per process.
const TEST_TARGET_BYTES: usize = 16 * 1024;

/// The stream size for this run: the full one only when measuring.
fn target_bytes() -> usize {
    if std::env::args().any(|a| a == "--bench") {
        TARGET_BYTES
    } else {
        TEST_TARGET_BYTES
    }
}

fn wl_line(i: usize) -> String {
    let body = format!(
        "wrz,{:.3},{:.3},{:.3},y,{:.2},0.002,1e-06;0;0;0;1e-06;0;0;0;1e-06,{},{},100.00,0",
        0.1 + (i % 7) as f64 * 0.01,
        -0.05,
        0.002,
        3.0 + (i % 5) as f64 * 0.1,
        1_600_000_000_000_000u64 + i as u64 * 100_000,
        1_600_000_000_000_500u64 + i as u64 * 100_000
    );
    format!("{body}*{:02x}\r\n", crc8(body.as_bytes()))
}

fn pd0_ensemble(i: usize) -> Vec<u8> {
    let (fixed_len, var_len, bt_len, hdr) = (59usize, 65usize, 81usize, 12usize);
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
    e[offs[0] + 25] = 2 << 3; // ship coordinates
    e[offs[1]..offs[1] + 2].copy_from_slice(&0x0080u16.to_le_bytes());
    let b = offs[2];
    e[b..b + 2].copy_from_slice(&0x0600u16.to_le_bytes());
    for k in 0..4 {
        e[b + 16 + 2 * k..b + 18 + 2 * k].copy_from_slice(&1000u16.to_le_bytes());
        let v = (i as i16 % 100) - 50 + k as i16;
        e[b + 24 + 2 * k..b + 26 + 2 * k].copy_from_slice(&v.to_le_bytes());
    }
    let cs = pd0_checksum(&e);
    e.extend(cs.to_le_bytes());
    e
}

fn sample(format: Format, i: usize) -> Vec<u8> {
    let s = match format {
        Format::WlSerial => wl_line(i),
        Format::WlJson => format!(
            "{{\"time\":100.0,\"vx\":{:.4},\"vy\":-0.05,\"vz\":0.002,\"fom\":0.002,\"covariance\":[[1e-6,0,0],[0,1e-6,0],[0,0,1e-6]],\"altitude\":3.2,\"transducers\":[{{\"id\":0,\"velocity\":0.1,\"distance\":3.5,\"rssi\":-30.0,\"nsd\":-88.0,\"beam_valid\":true}},{{\"id\":1,\"velocity\":0.1,\"distance\":3.5,\"rssi\":-30.0,\"nsd\":-88.0,\"beam_valid\":true}},{{\"id\":2,\"velocity\":0.1,\"distance\":3.5,\"rssi\":-30.0,\"nsd\":-88.0,\"beam_valid\":true}},{{\"id\":3,\"velocity\":0.1,\"distance\":3.5,\"rssi\":-30.0,\"nsd\":-88.0,\"beam_valid\":true}}],\"velocity_valid\":true,\"status\":0,\"format\":\"json_v3.1\",\"type\":\"velocity\",\"time_of_validity\":{},\"time_of_transmission\":{}}}\n",
            0.1 + (i % 7) as f64 * 0.01,
            1_600_000_000_000_000u64 + i as u64,
            1_600_000_000_000_500u64 + i as u64
        ),
        Format::Pd6 => format!(
            ":SA, -2.31, +1.45, 123.45\r\n:TS,09010112345678,35.0,+12.5,  10.0,1500.0,  0\r\n:BI,  +{:3},  +500,   -20,    +3,A\r\n:BS,  +{:3},  +500,   -20,A\r\n:BE,  +100,  +500,   -20,A\r\n:BD,     +0.00,     +0.00,     +0.00,  12.34,  0.00\r\n",
            100 + i % 100,
            100 + i % 100
        ),
        Format::Pd0 => return pd0_ensemble(i),
        Format::Pnorbt => nmea_sentence(&format!(
            "PNORBT7,{:.4},1.234,-1.234,0.{:04},0.1234,0.1234,0.0123,23.45,23.45,23.45,23.45",
            1452244916.7508 + i as f64 * 0.1,
            i % 10_000
        )),
        Format::Cerulean => nmea_sentence(&format!(
            "DVPDL,{},100000,0.000100,-0.000200,0.001000,0.0{:02},-0.005,0.001,87",
            160_401_000 + i * 100_000,
            i % 100
        )),
        Format::Nmea => nmea_sentence(&format!("HEHDT,{:.3},T", (i % 36_000) as f64 / 100.0)),
        Format::Auto => return sample(Format::WlSerial, i),
    };
    s.into_bytes()
}

fn stream(format: Format) -> (Vec<u8>, usize) {
    let target = target_bytes();
    let mut out = Vec::with_capacity(target + 4096);
    let mut n = 0;
    while out.len() < target {
        out.extend(sample(format, n));
        n += 1;
    }
    (out, n)
}

/// The baseline: count lines with memchr (what any line reader must do).
fn baseline_lines(bytes: &[u8]) -> usize {
    memchr::memchr_iter(b'\n', bytes).count()
}

/// A second, fuller baseline: split lines, check UTF-8, split fields.
fn baseline_fields(bytes: &[u8]) -> usize {
    bytes
        .split(|b| *b == b'\n')
        .filter_map(|l| std::str::from_utf8(l).ok())
        .map(|l| l.split(',').count())
        .sum()
}

fn baseline_pd0(bytes: &[u8]) -> usize {
    memchr::memmem::find_iter(bytes, &[0x7F, 0x7F]).count()
}

fn parsers(c: &mut Criterion) {
    let formats = [
        ("wl-serial", Format::WlSerial),
        ("wl-json", Format::WlJson),
        ("pd6", Format::Pd6),
        ("pd0", Format::Pd0),
        ("pnorbt", Format::Pnorbt),
        ("cerulean", Format::Cerulean),
        ("nmea-hdt", Format::Nmea),
        ("auto(wl-serial)", Format::Auto),
    ];
    let mut g = c.benchmark_group("parsers");
    for (name, format) in formats {
        let (bytes, n) = stream(format);
        eprintln!(
            "{name}: {} bytes, {n} reports, {:.1} bytes/report",
            bytes.len(),
            bytes.len() as f64 / n as f64
        );
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        if format == Format::Pd0 {
            g.bench_function(format!("{name}/baseline-memmem"), |b| {
                b.iter(|| baseline_pd0(black_box(&bytes)))
            });
        } else {
            g.bench_function(format!("{name}/baseline-memchr"), |b| {
                b.iter(|| baseline_lines(black_box(&bytes)))
            });
            g.bench_function(format!("{name}/baseline-fields"), |b| {
                b.iter(|| baseline_fields(black_box(&bytes)))
            });
        }
        let mut out: Vec<Decoded> = Vec::with_capacity(n * 8);
        g.bench_function(format!("{name}/decode"), |b| {
            b.iter(|| {
                let mut d = build_decoder(format, &DecoderOptions::default());
                out.clear();
                for chunk in black_box(&bytes).chunks(4096) {
                    d.push_into(chunk, 0, &mut out);
                }
                d.flush(&mut out);
                assert!(d.rejects().total() == 0);
                out.len()
            })
        });
    }
    g.finish();
}

/// Junk glued before each line (PD0: each ensemble): random bytes without
/// a line end, `junk_per_line` of them.
fn noisy_stream(format: Format, n: usize, junk_per_line: usize) -> (Vec<u8>, u64) {
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut junk = |out: &mut Vec<u8>| {
        let mut k = 0;
        while k < junk_per_line {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let b = rng as u8;
            if b != b'\n' && b != b'\r' {
                out.push(b);
                k += 1;
            }
        }
    };
    let mut out = Vec::new();
    let mut junk_bytes = 0u64;
    for i in 0..n {
        let report = sample(format, i);
        if format == Format::Pd0 {
            junk(&mut out);
            junk_bytes += junk_per_line as u64;
            out.extend(report);
            continue;
        }
        for line in report.split_inclusive(|b| *b == b'\n') {
            junk(&mut out);
            junk_bytes += junk_per_line as u64;
            out.extend(line);
        }
    }
    (out, junk_bytes)
}

fn decode_all(format: Format, bytes: &[u8], out: &mut Vec<Decoded>) -> reckon::sensors::Rejects {
    let mut d = build_decoder(format, &DecoderOptions::default());
    out.clear();
    for chunk in bytes.chunks(4096) {
        d.push_into(chunk, 0, out);
    }
    d.flush(out);
    d.rejects()
}

/// Clean vs 1 KiB of junk before every line: the same reports, so the
/// per-report time ratio is the cost of the resynchronisation.
fn noisy(c: &mut Criterion) {
    const JUNK: usize = 1024;
    let formats = [
        ("wl-serial", Format::WlSerial),
        ("pd6", Format::Pd6),
        ("pd0", Format::Pd0),
        ("pnorbt", Format::Pnorbt),
        ("cerulean", Format::Cerulean),
        ("nmea-hdt", Format::Nmea),
        ("auto(wl-serial)", Format::Auto),
    ];
    let mut g = c.benchmark_group("noisy");
    for (name, format) in formats {
        let (clean, n) = stream(format);
        let (noisy, junk_bytes) = noisy_stream(format, n, JUNK);
        let mut out: Vec<Decoded> = Vec::with_capacity(n * 8);
        // Same items, nothing rejected, every junk byte counted.
        decode_all(format, &clean, &mut out);
        let want = out.clone();
        let r = decode_all(format, &noisy, &mut out);
        assert_eq!(out, want, "{name}: the junk changed what decodes");
        if format != Format::Pd0 {
            // (PD0: a `7F 7F` in the junk is a header that fails, counted)
            assert_eq!(r.total(), 0, "{name}: {r:?}");
        }
        assert_eq!(r.junk_bytes, junk_bytes, "{name}");
        eprintln!(
            "{name}: {n} reports, clean {} bytes, noisy {} bytes ({junk_bytes} junk)",
            clean.len(),
            noisy.len()
        );
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("{name}/clean"), |b| {
            b.iter(|| decode_all(format, black_box(&clean), &mut out))
        });
        g.bench_function(format!("{name}/junk-1k-per-line"), |b| {
            b.iter(|| decode_all(format, black_box(&noisy), &mut out))
        });
    }
    g.finish();
}

criterion_group!(benches, parsers, noisy);
criterion_main!(benches);
