//! Deployment, security and bad-input tests (issue 7): the signing key file
//! (permissions, never logged or recorded, unsigned input refused), bad
//! configurations starting nothing, no shell-outs in the code, and bounded
//! property tests of the configuration loader and the tlog reader.

use crate::common;

use common::{process::*, pty::*, rig::Rig, wire::*};
use proptest::prelude::*;
use reckon::app::config::{Config, ConfigError};
use reckon::sim::autopilot::{SimAutopilotConfig, TruthState};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

/// A key with 32 distinct bytes (so its raw form is a meaningful needle).
fn test_key() -> ([u8; 32], String) {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(37).wrapping_add(11);
    }
    let hex = k.iter().map(|b| format!("{b:02x}")).collect();
    (k, hex)
}

fn write_key(dir: &Path, hex: &str, mode: u32) -> PathBuf {
    let p = dir.join("mavlink.key");
    std::fs::write(&p, format!("{hex}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
    p
}

fn truth(_t: f64) -> TruthState {
    TruthState {
        lat_deg: -33.85,
        lon_deg: 151.25,
        depth_m: 0.0,
        heading_deg: 30.0,
        roll_deg: 0.0,
        pitch_deg: 0.0,
        unix_time_us: 1_767_225_600_000_000,
    }
}

/// Does `hay` contain the key in any form (raw bytes, lower or upper hex)?
fn leaks(hay: &[u8], key: &[u8; 32], hex: &str) -> bool {
    let upper = hex.to_uppercase();
    [key.as_slice(), hex.as_bytes(), upper.as_bytes()]
        .iter()
        .any(|n| hay.windows(n.len()).any(|w| w == *n))
}

fn all_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(all_files(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

/// [`config_text`] as a [`Rig`] template: the rig's autopilot and
/// devices, the recorder in `rec` of the rig's directory.
fn config_text_template(signing: &str) -> String {
    config_text(
        "{url}",
        Path::new("{dvl}"),
        Path::new("{hdg}"),
        signing,
        Path::new("{dir}/rec"),
    )
}

fn config_text(url: &str, dvl: &Path, hdg: &Path, signing: &str, rec: &Path) -> String {
    format!(
        "[mavlink]\nurl = \"{url}\"\n{signing}\n[dvl]\npath = \"{}\"\nprotocol = \"wl-serial\"\n[heading]\npath = \"{}\"\nprotocol = \"nmea\"\n[outputs.gps_input]\nenabled = true\n[recorder]\ndir = \"{}\"\n",
        dvl.display(),
        hdg.display(),
        rec.display()
    )
}

#[test]
fn no_shell_outs_in_the_code() {
    // Everything under src/ and sim/ outside `#[cfg(test)]` modules.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = all_files(&root.join("src"));
    files.extend(all_files(&root.join("sim")));
    let mut checked = 0;
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "rs"))
    {
        let text = std::fs::read_to_string(f).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap();
        for needle in [
            "process::Command",
            "Command::new",
            "tokio::process",
            "libc::system",
        ] {
            assert!(
                !code.contains(needle),
                "{}: `{needle}`: reckon must not run other programs",
                f.display()
            );
        }
        checked += 1;
    }
    assert!(checked > 30, "only {checked} source files found");
}

#[test]
fn a_bad_configuration_starts_nothing() {
    // The link would be udpout/tcpout to our sockets: a started link sends a
    // HEARTBEAT (or connects) at once. The recorder directory must not appear.
    let dir = tempfile::tempdir().unwrap();
    let (dvl, hdg) = (PtyDevice::new(), PtyDevice::new());
    let (_, hex) = test_key();
    let key = write_key(dir.path(), &hex, 0o644);
    let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    udp.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let tcp = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    tcp.set_nonblocking(true).unwrap();
    let udp_url = format!("udpout:{}", udp.local_addr().unwrap());
    let tcp_url = format!("tcpout:{}", tcp.local_addr().unwrap());
    let rec = dir.path().join("rec");
    let signing = format!("[mavlink.signing]\nkey_file = \"{}\"\n", key.display());
    let cases = [
        // Unprotected key file (checked at load, like ssh).
        (
            config_text(&udp_url, &dvl.slave_path, &hdg.slave_path, &signing, &rec),
            "mavlink.signing.key_file",
        ),
        // A bad value in the last table.
        (
            config_text(&tcp_url, &dvl.slave_path, &hdg.slave_path, "", &rec)
                .replace("enabled = true\n", "enabled = true\ngps_id = 0\n"),
            "outputs.gps_input.gps_id",
        ),
        // A type error after the link and sensor tables.
        (
            config_text(&udp_url, &dvl.slave_path, &hdg.slave_path, "", &rec)
                .replace("[recorder]\n", "[recorder]\nmax_file_bytes = \"big\"\n"),
            "recorder.max_file_bytes",
        ),
    ];
    for (i, (text, key_name)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let t0 = Instant::now();
        let out = reckon()
            .args(["--log", "trace", "run", "--config"])
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(t0.elapsed() < Duration::from_secs(5), "slow refusal");
        assert_eq!(out.status.code(), Some(2), "{key_name}: {err}");
        let errors: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(errors.len(), 1, "one message: {err}");
        assert!(
            errors[0].contains(&format!("{}: {key_name}: ", path.display())),
            "{err}"
        );
        assert!(!rec.exists(), "{key_name}: recorder dir created");
        let mut buf = [0u8; 300];
        assert!(
            udp.recv_from(&mut buf).is_err(),
            "{key_name}: a frame was sent"
        );
        assert!(tcp.accept().is_err(), "{key_name}: the link connected");
    }
    // The key file message names the file and says why, never the key.
    let path = dir.path().join("bad0.toml");
    let out = reckon()
        .args(["run", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&key.display().to_string()) && err.contains("group or others"),
        "{err}"
    );
    assert!(!err.contains(&hex));
}

fn check(config: &Path, probe_s: &str) -> Output {
    reckon()
        .args(["--log", "trace", "check", "--probe-s", probe_s, "--config"])
        .arg(config)
        .output()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_key_is_enforced_and_never_printed_or_recorded() {
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            system_id: 3,
            ..Default::default()
        })
        .truth(truth)
        .dvl_pty()
        .heading_pty()
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, dir) = (&rig.sim, &rig.dir);
    let (key, hex) = test_key();
    // Referred to by a relative path: resolved against the config file.
    write_key(dir.path(), &hex, 0o600);
    let rec = dir.path().join("rec");
    let cfg = |allow: bool| {
        config_text_template(&format!(
            "[mavlink.signing]\nkey_file = \"mavlink.key\"\nallow_unsigned = {allow}\n"
        ))
    };
    let strict = rig.write_config("strict.toml", &cfg(false));
    let lenient = rig.write_config("lenient.toml", &cfg(true));

    // The simulated autopilot does not sign: with allow_unsigned = false its
    // heartbeats are dropped, with true it is found.
    let (s, l) = (strict.clone(), lenient.clone());
    let (strict_out, lenient_out) =
        tokio::task::spawn_blocking(move || (check(&s, "2"), check(&l, "5")))
            .await
            .unwrap();
    let so = String::from_utf8_lossy(&strict_out.stdout);
    assert_eq!(strict_out.status.code(), Some(1), "{so}");
    assert!(so.contains("no vehicle heartbeat"), "{so}");
    let lo = String::from_utf8_lossy(&lenient_out.stdout);
    assert!(
        lenient_out.status.success(),
        "{lo}{}",
        String::from_utf8_lossy(&lenient_out.stderr)
    );
    assert!(lo.contains("autopilot: system 3"), "{lo}");
    for o in [&strict_out, &lenient_out] {
        assert!(
            !leaks(&o.stdout, &key, &hex) && !leaks(&o.stderr, &key, &hex),
            "check printed the key"
        );
        assert!(!o.stderr.is_empty(), "--log trace logged nothing");
    }

    // `reckon run --log trace` with sensors: SIGTERM, exit 0, recorder flushed.
    let mut cmd = reckon();
    cmd.args(["--log", "trace", "run", "--config"])
        .arg(&lenient)
        .stdout(std::fs::File::create(dir.path().join("run.out")).unwrap());
    let mut child = Reckon::spawn(cmd, dir.path().join("run.log"));
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(2500) {
        let unix = 1_767_225_600_000_000 + t0.elapsed().as_micros() as u64;
        dvl.send(wrz([0.5, 0.0, 0.0], true, 5.0, unix).as_bytes());
        hdg.send(hehdt(30.0).as_bytes());
        tokio::time::sleep(Duration::from_millis(100)).await; // pacing the sensors
    }
    let (status, _) = child.stop();
    let text = child.log_bytes();
    let log_text = String::from_utf8_lossy(&text);
    assert!(status.success(), "{log_text}");
    assert!(log_text.contains("flight recorder closed"), "{log_text}");
    assert!(log_text.contains("TRACE"), "trace level was not on");
    assert!(!leaks(&text, &key, &hex), "the key is in the log");
    let out = std::fs::read(dir.path().join("run.out")).unwrap();
    assert!(!leaks(&out, &key, &hex));
    // The recorder was flushed on SIGTERM: DVL samples and signed outputs in it.
    let files = all_files(&rec);
    assert!(!files.is_empty(), "no recorder files");
    let mut dvl_records = 0;
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(!leaks(&bytes, &key, &hex), "the key is in {}", f.display());
        if f.extension().is_some_and(|e| e == "tlog") {
            let mut r = reckon::record::reader::TlogReader::new(bytes.as_slice());
            while let Some(rec) = r.next_record().unwrap() {
                dvl_records += (rec.header.msg_id == 42900) as u32;
            }
        }
    }
    assert!(dvl_records >= 5, "{dvl_records} DVL samples recorded");
    // Everything reckon sent was signed with the key (13-byte signature, incompat flag 1).
    let (received, raw) = sim.snapshot();
    assert!(!received.is_empty());
    let signing =
        mavlink::SigningData::from_config(mavlink::SigningConfig::new(key, 0, true, false));
    let verified = reckon::link::dialect::decode_all_signed(&raw, Some(&signing)).len();
    assert_eq!(
        verified,
        received.len(),
        "every frame verifies with the key"
    );
}

// ---- bounded property tests (a few hundred cases each, well under 10 s) ----

fn examples() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    v.sort();
    v
}

/// Parse and validate (devices not checked): never a panic; an error names a
/// dotted key, or the line.
fn load_text(text: &str) -> Result<(), String> {
    let r = Config::from_toml(text, "p.toml").and_then(|c| {
        c.validate(false)
            .map(|_| ())
            .map_err(|(key, reason)| ConfigError::Invalid {
                file: "p.toml".into(),
                key,
                reason,
            })
    });
    match r {
        Ok(()) => Ok(()),
        Err(ConfigError::Invalid { key, reason, .. }) => {
            let names = !key.is_empty() && key != "(top level)";
            if names || reason.contains("(line ") {
                Err(format!("{key}: {reason}"))
            } else {
                panic!("error names neither a key nor a line: {key}: {reason}\n---\n{text}")
            }
        }
        Err(e) => panic!("unexpected {e}"),
    }
}

#[derive(Debug, Clone)]
enum Mutation {
    DeleteLine(prop::sample::Index),
    DuplicateLine(prop::sample::Index),
    ReplaceValue(prop::sample::Index, String),
    Insert(prop::sample::Index, String),
    Truncate(prop::sample::Index),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let token = prop_oneof![
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e309".to_string()),
        Just("nan".to_string()),
        Just("\"\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        Just("99999999999999999999".to_string()),
        "[ -~]{0,12}",
    ];
    prop_oneof![
        any::<prop::sample::Index>().prop_map(Mutation::DeleteLine),
        any::<prop::sample::Index>().prop_map(Mutation::DuplicateLine),
        (any::<prop::sample::Index>(), token).prop_map(|(i, t)| Mutation::ReplaceValue(i, t)),
        (
            any::<prop::sample::Index>(),
            "[\\[\\]a-z_.=\" 0-9\n#'{},-]{0,16}"
        )
            .prop_map(|(i, t)| Mutation::Insert(i, t)),
        any::<prop::sample::Index>().prop_map(Mutation::Truncate),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    match m {
        Mutation::DeleteLine(i) => {
            lines.remove(i.index(lines.len()));
        }
        Mutation::DuplicateLine(i) => {
            let k = i.index(lines.len());
            lines.insert(k, lines[k].clone());
        }
        Mutation::ReplaceValue(i, t) => {
            let k = i.index(lines.len());
            if let Some((key, _)) = lines[k].split_once('=') {
                lines[k] = format!("{key}= {t}");
            }
        }
        Mutation::Insert(i, t) => {
            let joined = lines.join("\n");
            let mut k = i.index(joined.len() + 1);
            while !joined.is_char_boundary(k) {
                k -= 1;
            }
            return format!("{}{t}{}", &joined[..k], &joined[k..]);
        }
        Mutation::Truncate(i) => {
            let joined = lines.join("\n");
            let mut k = i.index(joined.len() + 1);
            while !joined.is_char_boundary(k) {
                k -= 1;
            }
            return joined[..k].to_string();
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn config_loader_never_panics_on_toml_ish_text(text in "[\\[\\]a-z_.=\" 0-9\n#'{},-]{0,300}") {
        let _ = load_text(&text);
    }

    #[test]
    fn config_loader_never_panics_on_bytes(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = load_text(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn config_loader_survives_mutated_examples(
        which in any::<prop::sample::Index>(),
        muts in prop::collection::vec(mutation(), 1..4),
    ) {
        let ex = examples();
        let mut text = ex[which.index(ex.len())].clone();
        for m in &muts {
            text = apply(&text, m);
        }
        let _ = load_text(&text);
    }

    #[test]
    fn tlog_reader_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..2000), seed_frame in any::<bool>()) {
        let mut data = bytes;
        if seed_frame {
            // A valid record in the middle of the noise.
            let hb = reckon::link::dialect::encode_v2(
                mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 },
                &reckon::link::dialect::AnyMessage::Apm(
                    reckon::link::dialect::apm::MavMessage::HEARTBEAT(Default::default()),
                ),
            );
            let mid = data.len() / 2;
            let mut rec = 1_767_225_600_000_000u64.to_be_bytes().to_vec();
            rec.extend_from_slice(&hb);
            data.splice(mid..mid, rec);
        }
        let mut r = reckon::record::reader::TlogReader::new(data.as_slice());
        let mut n = 0usize;
        while let Ok(Some(_)) = r.next_record() {
            n += 1;
            prop_assert!(n <= data.len(), "more records than bytes");
        }
    }
}

#[test]
fn systemd_unit_is_hardened_and_its_command_lines_parse() {
    let unit = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/reckon.service"),
    )
    .unwrap();
    for d in [
        "User=reckon",
        "SupplementaryGroups=dialout",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "ReadWritePaths=/var/lib/reckon /var/log/reckon",
        "Restart=on-failure",
        "CapabilityBoundingSet=\n",
    ] {
        assert!(unit.contains(d), "missing {d:?}");
    }
    // ExecStart/ExecStartPre are valid reckon command lines: with a missing
    // configuration they fail reading it (exit 2), not on an unknown flag.
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("reckon.toml");
    let mut n = 0;
    for line in unit.lines().filter(|l| l.starts_with("ExecStart")) {
        let cmd = line.split_once('=').unwrap().1;
        let mut words = cmd.split_whitespace();
        assert_eq!(words.next(), Some("/usr/local/bin/reckon"));
        let args: Vec<String> = words
            .map(|w| w.replace("/etc/reckon/reckon.toml", &missing.display().to_string()))
            .collect();
        let out = reckon().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{cmd}: {err}");
        assert!(err.contains("cannot read"), "{cmd}: {err}");
        n += 1;
    }
    assert_eq!(n, 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_reads_parameters_and_reports_devices() {
    let mut rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            system_id: 5,
            ..Default::default()
        })
        .truth(truth)
        .param("GPS2_TYPE", 14.0)
        .param("EK3_SRC1_POSXY", 3.0)
        .param("EK3_SRC1_VELXY", 0.0) // wrong for GPS_INPUT
        .dvl_pty()
        .heading_pty()
        .config_file(
            "check.toml",
            &config_text_template("").replace("protocol = \"wl-serial\"", "protocol = \"auto\""),
        )
        .start()
        .await;
    let (dvl, hdg) = rig.take_ptys();
    let (sim, dir, path) = (&rig.sim, &rig.dir, rig.config.clone());
    let run = |path: PathBuf, dvl: PtyDevice, hdg: PtyDevice, heading_talks: bool| {
        std::thread::spawn(move || {
            let mut child = reckon()
                .args(["check", "--probe-s", "3", "--devices-s", "2", "--config"])
                .arg(&path)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            let t0 = Instant::now();
            let mut i = 0u64;
            while child.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(20) {
                let unix = 1_767_225_600_000_000 + i * 100_000;
                dvl.send(wrz([0.5, 0.0, 0.0], true, 5.0, unix).as_bytes());
                if i.is_multiple_of(5) {
                    // A corrupted line: counted as a reject.
                    dvl.send(
                        wrz([0.5, 0.0, 0.0], true, 5.0, unix)
                            .replace("wrz,0.5", "wrz,0.6")
                            .as_bytes(),
                    );
                }
                if heading_talks {
                    hdg.send(hehdt(30.0).as_bytes());
                }
                i += 1;
                std::thread::sleep(Duration::from_millis(100));
            }
            (child.wait_with_output().unwrap(), dvl, hdg)
        })
    };
    let (out, dvl, hdg) =
        tokio::task::spawn_blocking(move || run(path.clone(), dvl, hdg, false).join().unwrap())
            .await
            .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let why = format!("{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{why}");
    assert!(stdout.contains("autopilot: system 5"), "{why}");
    assert!(stdout.contains("param GPS2_TYPE = 14: ok"), "{why}");
    assert!(stdout.contains("param EK3_SRC1_POSXY = 3: ok"), "{why}");
    assert!(
        stdout.contains("param EK3_SRC1_VELXY = 0: WRONG, gps_input needs 3"),
        "{why}"
    );
    let dvl_line = stdout
        .lines()
        .find(|l| l.contains("device dvl "))
        .expect(&why);
    assert!(
        dvl_line.contains("detected format wl-serial (configured auto)")
            && dvl_line.contains("bad_checksum"),
        "{dvl_line}"
    );
    let samples: u64 = dvl_line
        .split(": ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(samples >= 5, "{dvl_line}");
    let hdg_line = stdout
        .lines()
        .find(|l| l.contains("device heading "))
        .expect(&why);
    assert!(
        hdg_line.contains("0 samples") && hdg_line.contains("NO SAMPLE"),
        "{hdg_line}"
    );

    // Everything right: exit 0.
    sim.set_param("EK3_SRC1_VELXY", 3.0);
    let path = dir.path().join("check.toml");
    let (out, _, _) =
        tokio::task::spawn_blocking(move || run(path, dvl, hdg, true).join().unwrap())
            .await
            .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("param EK3_SRC1_VELXY = 3: ok"), "{stdout}");
    assert!(!stdout.contains("NO SAMPLE"), "{stdout}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_reads_px4_parameters_for_px4() {
    use reckon::sim::autopilot::{Flavour, SimTransport};
    let rig = Rig::builder()
        .autopilot(SimAutopilotConfig {
            flavour: Flavour::Px4,
            transport: SimTransport::Tcp,
            ..Default::default()
        })
        .truth(truth)
        .param("EKF2_EV_CTRL", 4.0) // velocity only: position bit missing
        .param("GPS2_TYPE", 0.0) // an ArduPilot name: must not be asked for
        .dvl_pty()
        .heading_pty()
        .config_file(
            "px4.toml",
            &config_text_template("").replace(
                "[outputs.gps_input]\nenabled = true\n",
                "[outputs.odometry]\nenabled = true\nflavour = \"px4\"\n",
            ),
        )
        .start()
        .await;
    let path = rig.config.clone();
    let out = tokio::task::spawn_blocking(move || {
        reckon()
            .args(["check", "--probe-s", "3", "--config"])
            .arg(&path)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let why = format!("{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{why}");
    assert!(stdout.contains("(MAV_AUTOPILOT_PX4)"), "{why}");
    assert!(
        stdout.contains("param EKF2_EV_CTRL = 4: WRONG, external vision needs bits 0b101 set"),
        "{why}"
    );
    assert_eq!(stdout.matches("param ").count(), 1, "{why}");
    drop(rig);
}

#[test]
fn check_reports_a_dvl_over_tcp() {
    use std::io::Write;
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let server = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        let t0 = Instant::now();
        let mut i = 0u64;
        while t0.elapsed() < Duration::from_secs(4) {
            let line = format!(
                "{{\"time\":100.0,\"vx\":0.5,\"vy\":0.0,\"vz\":0.0,\"fom\":0.002,\"covariance\":[[1e-6,0,0],[0,1e-6,0],[0,0,1e-6]],\"altitude\":3.2,\"transducers\":[],\"velocity_valid\":true,\"status\":0,\"format\":\"json_v3.1\",\"type\":\"velocity\",\"time_of_validity\":{t},\"time_of_transmission\":{t}}}\n",
                t = 1_767_225_600_000_000u64 + i * 100_000
            );
            if s.write_all(line.as_bytes()).is_err() {
                break;
            }
            i += 1;
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tcp.toml");
    std::fs::write(
        &path,
        format!("[mavlink]\nurl = \"udpout:127.0.0.1:9\"\nattitude_heading = \"always\"\n[dvl_tcp]\naddress = \"{addr}\"\n"),
    )
    .unwrap();
    let out = reckon()
        .args(["check", "--devices-s", "1.5", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let why = format!("{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{why}");
    let line = stdout
        .lines()
        .find(|l| l.contains(&format!("device dvl_tcp {addr}: ")))
        .expect(&why);
    assert!(
        line.contains("detected format wl-json (configured wl-json)"),
        "{line}"
    );
    let samples: u64 = line
        .split(": ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(samples >= 5, "{line}");
    drop(server);
}
