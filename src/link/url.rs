//! Connection strings: `udpin:`, `udpout:`, `tcpin:`, `tcpout:`, `serial:`.
//!
//! * `udpin:HOST:PORT`  — bind and listen; replies go to the last sender.
//! * `udpout:HOST:PORT` — send to (and receive from) HOST:PORT.
//! * `tcpin:HOST:PORT`  — listen and serve one client at a time.
//! * `tcpout:HOST:PORT` — connect as a client (reconnects when dropped).
//! * `serial:PATH:BAUD` — a serial port, e.g. `serial:/dev/ttyACM0:115200`.

use std::fmt;
use std::net::SocketAddr;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkUrl {
    UdpIn(SocketAddr),
    UdpOut(SocketAddr),
    TcpIn(SocketAddr),
    /// Host name or address and port; resolved at every connection attempt.
    TcpOut {
        host: String,
        port: u16,
    },
    Serial {
        path: String,
        baud: u32,
    },
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{url:?}: {reason} (expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT or serial:PATH:BAUD)")]
pub struct UrlError {
    pub url: String,
    pub reason: String,
}

fn err(url: &str, reason: impl Into<String>) -> UrlError {
    UrlError {
        url: url.to_string(),
        reason: reason.into(),
    }
}

fn split_host_port<'a>(url: &str, rest: &'a str) -> Result<(&'a str, u16), UrlError> {
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| err(url, "missing :PORT"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(err(url, "missing host"));
    }
    let port: u16 = port
        .parse()
        .map_err(|_| err(url, format!("port {port:?} is not a number in 0..=65535")))?;
    Ok((host, port))
}

fn socket_addr(url: &str, rest: &str, allow_port_zero: bool) -> Result<SocketAddr, UrlError> {
    let (host, port) = split_host_port(url, rest)?;
    if port == 0 && !allow_port_zero {
        return Err(err(url, "port 0 is not a destination"));
    }
    let ip: std::net::IpAddr = match host {
        "localhost" => std::net::Ipv4Addr::LOCALHOST.into(),
        h => h
            .parse()
            .map_err(|_| err(url, format!("{h:?} is not an IP address")))?,
    };
    Ok(SocketAddr::new(ip, port))
}

impl LinkUrl {
    pub fn parse(url: &str) -> Result<LinkUrl, UrlError> {
        let (scheme, rest) = url
            .split_once(':')
            .ok_or_else(|| err(url, "missing scheme"))?;
        match scheme {
            "udpin" => Ok(LinkUrl::UdpIn(socket_addr(url, rest, true)?)),
            "udpout" => Ok(LinkUrl::UdpOut(socket_addr(url, rest, false)?)),
            "tcpin" => Ok(LinkUrl::TcpIn(socket_addr(url, rest, true)?)),
            "tcpout" => {
                let (host, port) = split_host_port(url, rest)?;
                if port == 0 {
                    return Err(err(url, "port 0 is not a destination"));
                }
                if host.chars().any(|c| c.is_whitespace() || c == '/') {
                    return Err(err(url, format!("{host:?} is not a host name")));
                }
                Ok(LinkUrl::TcpOut {
                    host: host.to_string(),
                    port,
                })
            }
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| err(url, "missing :BAUD"))?;
                if path.is_empty() {
                    return Err(err(url, "missing device path"));
                }
                let baud: u32 = baud
                    .parse()
                    .map_err(|_| err(url, format!("baud {baud:?} is not a number")))?;
                if baud == 0 {
                    return Err(err(url, "baud 0"));
                }
                Ok(LinkUrl::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            other => Err(err(url, format!("unknown scheme {other:?}"))),
        }
    }
}

impl fmt::Display for LinkUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkUrl::UdpIn(a) => write!(f, "udpin:{a}"),
            LinkUrl::UdpOut(a) => write!(f, "udpout:{a}"),
            LinkUrl::TcpIn(a) => write!(f, "tcpin:{a}"),
            LinkUrl::TcpOut { host, port } => write!(f, "tcpout:{host}:{port}"),
            LinkUrl::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_scheme() {
        assert_eq!(
            LinkUrl::parse("udpin:0.0.0.0:14550").unwrap(),
            LinkUrl::UdpIn("0.0.0.0:14550".parse().unwrap())
        );
        assert_eq!(
            LinkUrl::parse("udpout:127.0.0.1:14551").unwrap(),
            LinkUrl::UdpOut("127.0.0.1:14551".parse().unwrap())
        );
        assert_eq!(
            LinkUrl::parse("tcpin:localhost:5760").unwrap(),
            LinkUrl::TcpIn("127.0.0.1:5760".parse().unwrap())
        );
        assert_eq!(
            LinkUrl::parse("tcpout:blueos.local:5777").unwrap(),
            LinkUrl::TcpOut {
                host: "blueos.local".into(),
                port: 5777
            }
        );
        assert_eq!(
            LinkUrl::parse("serial:/dev/ttyACM0:115200").unwrap(),
            LinkUrl::Serial {
                path: "/dev/ttyACM0".into(),
                baud: 115200
            }
        );
        assert_eq!(
            LinkUrl::parse("udpout:[::1]:14550").unwrap(),
            LinkUrl::UdpOut("[::1]:14550".parse().unwrap())
        );
    }

    #[test]
    fn refuses_bad_urls_with_a_reason() {
        for bad in [
            "",
            "udp:1.2.3.4:5",
            "udpin:1.2.3.4",
            "udpout:1.2.3.4:99999",
            "udpout:1.2.3.4:0",
            "udpout:notanip:14550",
            "tcpout::5760",
            "serial:/dev/ttyUSB0",
            "serial:/dev/ttyUSB0:fast",
            "serial::115200",
        ] {
            let e = LinkUrl::parse(bad).unwrap_err();
            assert!(!e.reason.is_empty(), "{bad}");
            assert!(e.to_string().contains("expected udpin"), "{e}");
        }
    }

    #[test]
    fn display_round_trips() {
        for u in [
            "udpin:0.0.0.0:14550",
            "tcpout:host:1",
            "serial:/dev/x:57600",
        ] {
            assert_eq!(LinkUrl::parse(u).unwrap().to_string(), u);
        }
    }
}
