//! TCP sensor input (the Water Linked DVL's JSON interface, port 16171):
//! the same supervised task as [`super::serial`], over a TCP connection.

use super::mounting::Mounting;
use super::serial::{secs, source_task, RawChunk, SensorTask, SourceSettings};
use super::wl_json::WL_JSON_PORT;
use super::{Decoded, DecoderOptions, Format};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use tokio::sync::mpsc;

fn default_protocol() -> Format {
    Format::WlJson
}
fn default_silent_after_s() -> f64 {
    2.0
}
fn default_reopen_min_s() -> f64 {
    0.1
}
fn default_reopen_max_s() -> f64 {
    5.0
}

/// One TCP sensor source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TcpConfig {
    /// `host:port`; a bare host gets port 16171.
    pub address: String,
    #[serde(default = "default_protocol")]
    pub protocol: Format,
    /// Lines written after each connect (JSON commands for `wl-json`, e.g.
    /// `{"command":"reset_dead_reckoning"}`).
    #[serde(default)]
    pub startup_commands: Vec<String>,
    #[serde(default = "default_silent_after_s")]
    pub silent_after_s: f64,
    #[serde(default = "default_reopen_min_s")]
    pub reopen_min_s: f64,
    #[serde(default = "default_reopen_max_s")]
    pub reopen_max_s: f64,
    #[serde(default)]
    pub mounting: Mounting,
}

impl TcpConfig {
    pub fn new(address: impl Into<String>) -> Self {
        Self {
            address: address.into(),
            protocol: default_protocol(),
            startup_commands: Vec::new(),
            silent_after_s: default_silent_after_s(),
            reopen_min_s: default_reopen_min_s(),
            reopen_max_s: default_reopen_max_s(),
            mounting: Mounting::default(),
        }
    }

    /// The address with the default port added when missing.
    pub fn socket_address(&self) -> String {
        if self.address.contains(':') {
            self.address.clone()
        } else {
            format!("{}:{WL_JSON_PORT}", self.address)
        }
    }
}

/// Connect to `config.address` and run until `decoded`'s receiver is dropped.
pub fn tcp_task(
    config: TcpConfig,
    clock: impl Fn() -> u64 + Send + Sync + 'static,
    decoded: mpsc::Sender<Decoded>,
    raw: Option<mpsc::Sender<RawChunk>>,
) -> SensorTask {
    let address = config.socket_address();
    let settings = SourceSettings {
        name: address.clone(),
        protocol: config.protocol,
        startup_commands: config.startup_commands.clone(),
        silent_after: secs(config.silent_after_s, 2.0),
        reopen_min: secs(config.reopen_min_s, 0.1),
        reopen_max: secs(config.reopen_max_s, 5.0),
        options: DecoderOptions {
            mounting: config.mounting.clone(),
            ..DecoderOptions::default()
        },
    };
    let opener = move || {
        let address = address.clone();
        async move {
            let s = tokio::net::TcpStream::connect(address).await?;
            s.set_nodelay(true)?;
            Ok(s)
        }
    };
    source_task(settings, opener, Arc::new(clock), decoded, raw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;
    use tokio::io::AsyncWriteExt;

    async fn within<T>(f: impl std::future::Future<Output = T>) -> T {
        tokio::time::timeout(Duration::from_secs(5), f)
            .await
            .expect("timed out")
    }

    #[tokio::test]
    async fn json_over_tcp_with_reconnect() {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let (tx, mut rx) = mpsc::channel(16);
        let mut cfg = TcpConfig::new(addr);
        cfg.reopen_min_s = 0.01;
        let t = tcp_task(cfg, || 1234, tx, None);
        let mut h = crate::sensors::serial::SensorHandle {
            task: tokio::spawn(t.run),
            health: t.health,
        };
        let line =
            b"{\"vx\":0.1,\"vy\":0.2,\"vz\":0.3,\"velocity_valid\":true,\"type\":\"velocity\"}\n";
        for round in 1..=2u64 {
            let (mut sock, _) = within(listener.accept()).await.unwrap();
            sock.write_all(line).await.unwrap();
            let Decoded::Dvl(s) = within(rx.recv()).await.unwrap() else {
                panic!()
            };
            assert_eq!((s.velocity_frd_m_s, s.time_us), ([0.1, 0.2, 0.3], 1234));
            within(
                h.health
                    .wait_for(|s| s.samples == round && s.opens == round),
            )
            .await
            .unwrap();
            drop(sock);
        }
        drop(rx);
        within(&mut h.task).await.unwrap();
    }

    #[test]
    fn default_port() {
        assert_eq!(
            TcpConfig::new("192.168.194.95").socket_address(),
            "192.168.194.95:16171"
        );
    }
}
