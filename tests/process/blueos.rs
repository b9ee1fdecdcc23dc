//! The BlueOS extension (deploy/blueos/): the Dockerfile's labels parse as
//! the JSON BlueOS expects, the entrypoint writes the default
//! configuration once and keeps the user's afterwards, and the shipped
//! default (config/blueos.toml) is valid, serves the page and matches the
//! image's permissions. (The image itself cannot be built here: no Docker.)

use reckon::app::config::Config;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The Dockerfile's instructions, with `\`-newline continuations joined as
/// Docker joins them and comments dropped.
fn instructions(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    for line in text.lines() {
        if cur.is_empty() && (line.trim_start().starts_with('#') || line.trim().is_empty()) {
            continue;
        }
        match line.strip_suffix('\\') {
            Some(l) => cur.push_str(l),
            None => {
                cur.push_str(line);
                out.push(std::mem::take(&mut cur));
            }
        }
    }
    assert!(cur.is_empty(), "dangling continuation: {cur}");
    out
}

/// `LABEL key=value` pairs (one per instruction, value in '…' or "…").
fn labels(text: &str) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for ins in instructions(text) {
        let Some(rest) = ins.strip_prefix("LABEL ") else {
            continue;
        };
        let (k, v) = rest
            .split_once('=')
            .unwrap_or_else(|| panic!("LABEL without '=': {ins}"));
        let v = v.trim();
        let q = v.chars().next().unwrap();
        assert!(
            (q == '\'' || q == '"') && v.ends_with(q) && v.len() >= 2,
            "LABEL {k}: value must be one quoted string: {v}"
        );
        let inner = &v[1..v.len() - 1];
        assert!(!inner.contains(q), "LABEL {k}: stray quote");
        assert!(
            m.insert(k.trim().to_string(), inner.to_string()).is_none(),
            "LABEL {k} twice"
        );
    }
    m
}

fn json(labels: &BTreeMap<String, String>, k: &str) -> Value {
    let v = labels.get(k).unwrap_or_else(|| panic!("no LABEL {k}"));
    serde_json::from_str(v).unwrap_or_else(|e| panic!("LABEL {k} is not JSON ({e}): {v}"))
}

fn blueos_config() -> Config {
    let p = root().join("config/blueos.toml");
    Config::from_toml(&std::fs::read_to_string(&p).unwrap(), "blueos.toml")
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn dockerfile_labels_are_the_json_blueos_expects() {
    let text = std::fs::read_to_string(root().join("deploy/blueos/Dockerfile")).unwrap();
    let l = labels(&text);
    assert_eq!(
        l["version"],
        env!("CARGO_PKG_VERSION"),
        "image version = crate version"
    );
    assert_eq!(l["type"], "device-integration");
    assert!(l["requirements"].starts_with("core >= "));
    assert!(l["readme"].starts_with("https://") && l["readme"].ends_with("docs/blueos.md"));

    let p = json(&l, "permissions");
    let hc = &p["HostConfig"];
    assert_eq!(
        hc["NetworkMode"], "host",
        "host network: MAVLink router, DVL, page"
    );
    let binds: Vec<&str> = hc["Binds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_str().unwrap())
        .collect();
    assert!(
        binds.contains(&"/usr/blueos/extensions/reckon:/data"),
        "a bound folder for config, state and logs: {binds:?}"
    );
    assert!(
        binds.contains(&"/dev:/dev"),
        "serial devices bound: {binds:?}"
    );
    let rules: Vec<&str> = hc["DeviceCgroupRules"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    for major in ["188", "166"] {
        // ttyUSB, ttyACM: the USB serial adapters a DVL or heading sensor hangs on
        assert!(
            rules.contains(&format!("c {major}:* rmw").as_str()),
            "{rules:?}"
        );
    }
    // The page's port is the one the shipped configuration listens on.
    let listen: std::net::SocketAddr = blueos_config()
        .web
        .listen
        .expect("the BlueOS configuration turns the page on")
        .parse()
        .unwrap();
    let port = format!("{}/tcp", listen.port());
    assert!(
        p["ExposedPorts"].get(&port).is_some(),
        "{port} not exposed: {p}"
    );

    let authors = json(&l, "authors");
    let a = authors.as_array().unwrap();
    assert!(
        !a.is_empty()
            && a.iter()
                .all(|a| a["name"].is_string() && a["email"].is_string())
    );
    let c = json(&l, "company");
    for k in ["name", "about", "email"] {
        assert!(c[k].is_string(), "company.{k}");
    }
    let tags = json(&l, "tags");
    assert!(tags.as_array().unwrap().iter().all(Value::is_string));
    let links = json(&l, "links");
    assert!(links["website"].is_string() && links["support"].is_string());

    // Multi-stage, for the Pi's architectures, running the entrypoint.
    let ins = instructions(&text);
    let froms: Vec<&String> = ins.iter().filter(|i| i.starts_with("FROM ")).collect();
    assert!(froms.len() >= 2, "multi-stage build");
    assert!(text.contains("linux/arm64") && text.contains("linux/arm/v7"));
    assert!(
        text.contains("aarch64-unknown-linux-gnu")
            && text.contains("armv7-unknown-linux-gnueabihf")
    );
    assert!(ins
        .iter()
        .any(|i| i == "ENTRYPOINT [\"/usr/local/bin/reckon-entrypoint\"]"));
    assert!(ins
        .iter()
        .any(|i| i.starts_with("COPY config/blueos.toml ")));
}

#[test]
fn shipped_blueos_configuration_is_valid_and_keeps_everything_in_the_bound_folder() {
    let c = blueos_config();
    c.validate(false)
        .unwrap_or_else(|(k, r)| panic!("{k}: {r}"));
    assert!(c.dvl_tcp.is_some(), "Water Linked A50 over TCP JSON");
    assert!(
        c.mavlink.url.starts_with("tcpout:127.0.0.1:")
            || c.mavlink.url.starts_with("udpout:127.0.0.1:")
    );
    assert!(c.recorder.enabled);
    // Relative paths: next to the configuration, i.e. in /data.
    assert!(c.state_file.as_ref().unwrap().is_relative());
    assert!(c.recorder.dir.is_relative());
    let listen: std::net::SocketAddr = c.web.listen.unwrap().parse().unwrap();
    assert!(
        listen.ip().is_unspecified(),
        "reachable from the BlueOS page"
    );
}

#[test]
fn entrypoint_writes_the_default_once_and_keeps_the_users_configuration() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    std::fs::create_dir(&data).unwrap();
    let run = || {
        let out = Command::new("sh")
            .arg(root().join("deploy/blueos/entrypoint.sh"))
            .env("RECKON_DATA", &data)
            .env("RECKON_DEFAULT_CONFIG", root().join("config/blueos.toml"))
            .env("RECKON_BIN", "echo")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let cfg = data.join("reckon.toml");
    let (stdout, stderr) = run();
    assert_eq!(stdout.trim(), format!("run --config {}", cfg.display()));
    assert!(
        stderr.contains("wrote the default configuration"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&cfg).unwrap(),
        std::fs::read(root().join("config/blueos.toml")).unwrap()
    );
    assert!(data.join("logs").is_dir());
    assert!(!data.join("reckon.toml.tmp").exists());

    // The user's edit survives a restart.
    let edited = "# mine\n".to_string() + &std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, &edited).unwrap();
    let (_, stderr) = run();
    assert!(stderr.contains("using"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), edited);
}
