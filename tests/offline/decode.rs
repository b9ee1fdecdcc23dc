//! End-to-end tests of `reckon decode` (the binary, via std::process).

use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output, Stdio};

fn run_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .arg("decode")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn reckon");
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(input).unwrap();
    drop(stdin);
    child.wait_with_output().unwrap()
}

fn lines(o: &Output) -> Vec<Value> {
    String::from_utf8(o.stdout.clone())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).expect("stdout is JSON lines"))
        .collect()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    ]
}

fn close(a: [f64; 3], b: [f64; 3]) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-9, "{a:?} != {b:?}");
    }
}

const WRZ: &str =
    "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50";

#[test]
fn wl_serial_from_file_with_rejects_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dvl.txt");
    let bad = WRZ.replace("*50", "*51");
    std::fs::write(
        &path,
        format!(
            "{WRZ}\r\n{bad}\r\nwru,0,0.070,1.10,-40,-95*9c\r\nwrx,1164.94,0.000,0.000,0.000,2.707,-1.00,n,1*39\r\n"
        ),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["decode", "--format", "wl-serial"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let l = lines(&o);
    assert_eq!(l.len(), 2, "only the samples: {l:?}");
    assert_eq!(l[0]["type"], "dvl");
    close(vec3(&l[0]["velocity_frd_m_s"]), [0.12, -0.4, 2.0]);
    assert_eq!(l[0]["valid"], true);
    assert_eq!(l[0]["fom_m_s"], 1.855);
    assert_eq!(l[0]["altitude_m"], 1.3);
    assert_eq!(l[0]["time_of_validity_us"], 7);
    assert_eq!(l[1]["valid"], false); // lost bottom lock
    let e = stderr(&o);
    assert!(e.contains("samples=2"), "{e}");
    assert!(e.contains("bad_checksum=1"), "{e}");
}

#[test]
fn missing_file_fails_clearly() {
    let o = Command::new(env!("CARGO_BIN_EXE_reckon"))
        .args(["decode", "--format", "nmea", "/definitely/not/here.txt"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("/definitely/not/here.txt"),
        "{}",
        stderr(&o)
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn nmea_heading_and_gps() {
    let input = "$HEHDT,116.581,T*25\r\n$PIXSE,ATITUD,-1.641,-0.490*6D\r\n$HEHDT,116.581,T*25\r\n\
                 $INHDG,180,5,W,10,W*6D\r\n$HEHDT,116.581,T*24\r\n\
                 $GNGGA,001043.00,4404.14036,N,12118.85961,W,1,12,0.98,1113.0,M,-21.3,M,,*47\r\n";
    let o = run_stdin(&["--format", "nmea"], input.as_bytes());
    assert!(o.status.success());
    let l = lines(&o);
    assert_eq!(l.len(), 4, "{l:?}");
    assert_eq!(l[0]["type"], "heading");
    assert_eq!(l[0]["heading_deg"], 116.581);
    assert!(l[0].get("roll_deg").is_none());
    assert_eq!(l[1]["roll_deg"], -1.641);
    assert_eq!(l[1]["pitch_deg"], -0.49);
    assert!((l[2]["heading_deg"].as_f64().unwrap() - 165.0).abs() < 1e-9);
    assert_eq!(l[3]["type"], "gps");
    assert_eq!(l[3]["fix_type"], 3);
    assert!(stderr(&o).contains("bad_checksum=1"));
}

#[test]
fn magnetic_heading_needs_variation() {
    // $HCHDM,100.0,M with its checksum
    let payload = "HCHDM,100.0,M";
    let cs = payload.bytes().fold(0u8, |a, b| a ^ b);
    let line = format!("${payload}*{cs:02X}\r\n");
    let o = run_stdin(&["--format", "nmea"], line.as_bytes());
    assert!(lines(&o).is_empty(), "magnetic only: not a heading sample");
    let o = run_stdin(&["--format", "nmea", "--all"], line.as_bytes());
    assert_eq!(lines(&o)[0]["type"], "magnetic_heading");
    let o = run_stdin(
        &["--format", "nmea", "--magnetic-variation-deg", "-12"],
        line.as_bytes(),
    );
    let l = lines(&o);
    assert_eq!(l[0]["type"], "heading");
    assert!((l[0]["heading_deg"].as_f64().unwrap() - 88.0).abs() < 1e-9);
}

#[test]
fn pd0_spec_vector_and_auto_detection_with_mounting() {
    let hex = "7F 7F 59 00 00 01 08 00 00 06 01 00 00 00 00 00 00 05 E8 03 00 00 00 00 \
               BA 04 A6 04 B5 04 B0 04 9C FF 0C FE 14 00 03 00 00 00 00 00 00 00 00 00 64 64 64 64";
    let mut e: Vec<u8> = hex
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect();
    e.extend([0u8; 37]);
    e.extend([0x78, 0x09]);
    let mut stream = b"\x01\x02junk".to_vec();
    stream.extend(&e);
    stream.extend(&e);
    for format in ["pd0", "auto"] {
        let o = run_stdin(&["--format", format], &stream);
        assert!(o.status.success());
        let l = lines(&o);
        assert_eq!(l.len(), 2, "{format}: {}", stderr(&o));
        close(vec3(&l[0]["velocity_frd_m_s"]), [0.5, 0.1, 0.02]);
    }
    let o = run_stdin(&["--format", "auto"], &stream);
    assert!(stderr(&o).contains("detected pd0"), "{}", stderr(&o));
    // DVL forward points to starboard: its forward 0.5 is the vehicle's starboard.
    let o = run_stdin(&["--format", "pd0", "--mounting-yaw-deg", "90"], &e);
    let l = lines(&o);
    close(vec3(&l[0]["velocity_frd_m_s"]), [-0.1, 0.5, 0.02]);
}

#[test]
fn pd6_pnorbt_cerulean_json() {
    let o = run_stdin(
        &["--format", "pd6"],
        b":BS,  +100,  +500,   -20,A\r\n:BD,  +0.00,  +0.00,  +0.00,  12.34,  0.00\r\n",
    );
    let l = lines(&o);
    close(vec3(&l[0]["velocity_frd_m_s"]), [0.5, 0.1, 0.02]);
    assert_eq!(l[0]["altitude_m"], 12.34);

    let o = run_stdin(&["--format", "pnorbt"], b"$PNORBT7,1452244916.7508,1.234,-1.234,0.1234,0.1234,0.1234,12.34,23.45,23.45,23.45,23.45*39\r\n");
    let l = lines(&o);
    assert_eq!(l[0]["fom_m_s"], 12.34);

    let o = run_stdin(
        &["--format", "cerulean"],
        b"$DVPDL,160401000,100000,0.000000,-0.000000,-0.000000,0.000,-0.000,-0.000,0*55\r\n",
    );
    let l = lines(&o);
    assert_eq!(l[0]["valid"], false);

    let json = r#"{"vx":0.1,"vy":0.2,"vz":0.3,"fom":0.01,"altitude":3.0,"velocity_valid":true,"type":"velocity"}"#;
    let o = run_stdin(
        &["--format", "wl-json", "--all"],
        format!("{json}\n{{broken\n").as_bytes(),
    );
    let l = lines(&o);
    assert_eq!(l.len(), 1);
    close(vec3(&l[0]["velocity_frd_m_s"]), [0.1, 0.2, 0.3]);
    assert!(stderr(&o).contains("malformed=1"));
}

#[test]
fn garbage_input_is_readable_and_prints_nothing() {
    let junk: Vec<u8> = (0..20_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    for format in ["wl-serial", "nmea", "pd0", "auto"] {
        let o = run_stdin(&["--format", format], &junk);
        assert!(o.status.success(), "{format}");
        assert!(o.stdout.is_empty(), "{format}");
    }
}

#[test]
fn line_noise_before_sentences_is_skipped_and_counted() {
    // Junk without line breaks glued to the front of each sentence (bytes
    // 0x00..0xFF except CR/LF, with `$` and `w` among them): both decode,
    // the junk is counted on stderr, nothing is rejected.
    let junk: Vec<u8> = (0u8..=255).filter(|b| *b != b'\n' && *b != b'\r').collect();
    let mut input = junk.clone();
    input.extend(b"$HEHDT,116.581,T*25\r\n");
    input.extend(&junk);
    input.extend(b"wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\r\n");
    let o = run_stdin(&["--format", "auto"], &input);
    assert!(o.status.success(), "{}", stderr(&o));
    let l = lines(&o);
    assert_eq!(l.len(), 2, "{l:?}");
    assert_eq!(l[0]["heading_deg"], 116.581);
    close(vec3(&l[1]["velocity_frd_m_s"]), [0.007, 0.017, 0.006]);
    let e = stderr(&o);
    assert!(e.contains("(detected nmea)"), "{e}");
    assert!(e.contains("rejected=0"), "{e}");
    assert!(
        e.contains(&format!("junk_bytes={} resyncs=2", 2 * junk.len())),
        "{e}"
    );
}
