//! `[web]`: the read-only status page (off unless `listen` is set).

use serde::{Deserialize, Serialize};
use std::net::SocketAddr;

/// The `[web]` table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WebConfig {
    /// `IP:PORT` to serve the status page on, e.g. `"127.0.0.1:8765"`;
    /// absent: no web server (the default).
    pub listen: Option<String>,
    /// Connections served at once; more get `503` and are closed.
    pub max_connections: usize,
    /// Connections served at once to one client address (at most
    /// `max_connections`); more from that address get `503`, so no single
    /// client can take every slot.
    pub max_connections_per_address: usize,
}

impl Default for WebConfig {
    fn default() -> Self {
        WebConfig {
            listen: None,
            max_connections: 32,
            max_connections_per_address: 8,
        }
    }
}

impl WebConfig {
    /// The address to bind, `Ok(None)` when the page is off, or `Err((dotted key, reason))`.
    pub fn validate(&self) -> Result<Option<SocketAddr>, (String, String)> {
        if !(1..=1024).contains(&self.max_connections) {
            return Err((
                "web.max_connections".into(),
                format!("{} is outside 1..=1024", self.max_connections),
            ));
        }
        if !(1..=self.max_connections).contains(&self.max_connections_per_address) {
            return Err((
                "web.max_connections_per_address".into(),
                format!(
                    "{} is outside 1..=max_connections ({})",
                    self.max_connections_per_address, self.max_connections
                ),
            ));
        }
        match &self.listen {
            None => Ok(None),
            Some(s) => s.parse::<SocketAddr>().map(Some).map_err(|_| {
                (
                    "web.listen".into(),
                    format!("{s:?} is not IP:PORT (e.g. \"127.0.0.1:8765\" or \"0.0.0.0:8765\")"),
                )
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listen_must_be_ip_and_port() {
        let mut c = WebConfig::default();
        assert_eq!(c.validate(), Ok(None));
        c.listen = Some("0.0.0.0:8765".into());
        assert_eq!(c.validate(), Ok(Some("0.0.0.0:8765".parse().unwrap())));
        for bad in ["localhost", "127.0.0.1", "127.0.0.1:99999", ""] {
            c.listen = Some(bad.into());
            let (k, r) = c.validate().unwrap_err();
            assert_eq!(k, "web.listen");
            assert!(r.contains("IP:PORT"), "{r}");
        }
        c.listen = None;
        c.max_connections_per_address = 33;
        assert_eq!(
            c.validate().unwrap_err().0,
            "web.max_connections_per_address"
        );
        c.max_connections_per_address = 0;
        assert_eq!(
            c.validate().unwrap_err().0,
            "web.max_connections_per_address"
        );
        c.max_connections_per_address = 8;
        c.max_connections = 0;
        assert_eq!(c.validate().unwrap_err().0, "web.max_connections");
    }
}
