//! The read-only status page of `reckon run` and its JSON API (`[web]`).
//!
//! ```text
//! run loop ── StatusBoard::publish (1 Hz) ── watch<Arc<StatusView>> ──▶ web thread ──▶ browsers
//! ```
//!
//! The navigator never waits for the web side: the run loop replaces the
//! value in a `watch` channel (never blocks, never queues), and the web
//! server — on a thread and runtime of its own — only reads it. Everything
//! is bounded: connections (`max_connections`, more get `503`), connections
//! per client address (`max_connections_per_address`, below the global
//! limit, more get `503`: one client cannot starve the page), request
//! head size ([`MAX_HEAD_BYTES`], `431`), URL length ([`MAX_URI_BYTES`],
//! `414`), time to send the head ([`HEADER_TIMEOUT`], `408` and closed), handler time
//! ([`REQUEST_TIMEOUT`], `408`), connection lifetime ([`CONNECTION_MAX`]).
//! The API contract is docs/web.md; the page (src/web/assets/) uses only it.

pub mod board;
pub mod config;
pub mod limits;
pub mod routes;

pub use config::WebConfig;

use crate::web::board::StatusView;
use crate::web::limits::{AddressSlot, PerAddress};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::{watch, Semaphore};

/// Largest request head (request line + headers) read.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;
/// Longest URL (path + query) answered; longer gets `414`.
pub const MAX_URI_BYTES: usize = 2048;
/// A client must send its whole request head within this time (short: an
/// idle connection holds a slot no longer than this).
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(2);
/// A handler must answer within this time (`408` otherwise).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);
/// A connection (keep-alive included) lives at most this long.
pub const CONNECTION_MAX: Duration = Duration::from_secs(600);

/// What the handlers read: the latest published view, and the logs.
#[derive(Clone)]
pub struct WebState {
    pub view: watch::Receiver<Arc<StatusView>>,
    /// The recorder's directory (`None`: recorder off, no logs listed).
    pub logs_dir: Option<PathBuf>,
}

/// A bound, not yet serving, status page.
pub struct WebServer {
    listener: std::net::TcpListener,
    max_connections: usize,
    max_per_address: usize,
}

impl WebServer {
    /// Bind `addr` (fails at start, before any navigation, with a clear error).
    pub async fn bind(addr: SocketAddr, cfg: &WebConfig) -> std::io::Result<WebServer> {
        let listener = std::net::TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(WebServer {
            listener,
            max_connections: cfg.max_connections,
            max_per_address: cfg.max_connections_per_address.min(cfg.max_connections),
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serve until `shutdown` turns true (or its sender is dropped), on a
    /// thread of its own with its own single-threaded runtime: no request is
    /// ever handled on the navigator's worker threads.
    pub fn spawn(
        self,
        state: WebState,
        shutdown: watch::Receiver<bool>,
    ) -> std::io::Result<std::thread::JoinHandle<()>> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        std::thread::Builder::new()
            .name("reckon-web".into())
            .spawn(move || {
                rt.block_on(async move {
                    match TcpListener::from_std(self.listener) {
                        Ok(l) => {
                            let limits = Limits {
                                slots: Arc::new(Semaphore::new(self.max_connections)),
                                per_address: PerAddress::new(self.max_per_address),
                            };
                            serve(l, limits, state, shutdown).await
                        }
                        Err(e) => tracing::error!(error = %e, "web: cannot serve"),
                    }
                })
            })
    }
}

/// The connection limits: global slots and per-address slots.
struct Limits {
    slots: Arc<Semaphore>,
    per_address: PerAddress,
}

/// The slots one connection holds (given back when it ends), or why it is refused.
type Slots = (tokio::sync::OwnedSemaphorePermit, AddressSlot);

impl Limits {
    /// Slots for a connection from `peer`: a global one and one of its
    /// address's (refused, the global one is given back at once: one
    /// address never holds more than its share). When both are full the
    /// answer says the server is full.
    fn admit(&self, peer: SocketAddr) -> Result<Slots, &'static str> {
        let Ok(permit) = self.slots.clone().try_acquire_owned() else {
            return Err(GLOBAL_BODY);
        };
        let Some(mine) = self.per_address.try_acquire(peer.ip()) else {
            return Err(PER_ADDRESS_BODY);
        };
        Ok((permit, mine))
    }
}

const GLOBAL_BODY: &str = "{\"error\":\"too many connections\"}";
const PER_ADDRESS_BODY: &str = "{\"error\":\"too many connections from this address\"}";

async fn serve(
    listener: TcpListener,
    limits: Limits,
    state: WebState,
    mut shutdown: watch::Receiver<bool>,
) {
    let router = routes::router(state);
    let mut refused: u64 = 0;
    loop {
        let accepted = tokio::select! {
            _ = shutdown.changed() => break,
            a = listener.accept() => a,
        };
        let (stream, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // E.g. out of file descriptors: wait instead of spinning.
                tracing::warn!(error = %e, "web: accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let slots = match limits.admit(peer) {
            Ok(s) => s,
            Err(body) => {
                refused += 1;
                if refused.is_power_of_two() {
                    tracing::warn!(%peer, refused, reason = body, "web: too many connections, refusing");
                }
                tokio::spawn(refuse(stream, body));
                continue;
            }
        };
        let service = TowerToHyperService::new(router.clone());
        // A second handle on the socket, to say 408 to a client too slow to send its head.
        let (stream, spare) = match split_spare(stream) {
            Ok(s) => s,
            Err(e) => {
                tracing::debug!(%peer, error = %e, "web: cannot set up the connection");
                continue;
            }
        };
        tokio::spawn(async move {
            let mut http = hyper::server::conn::http1::Builder::new();
            http.timer(TokioTimer::new())
                .header_read_timeout(HEADER_TIMEOUT)
                .max_buf_size(MAX_HEAD_BYTES)
                .max_headers(64);
            let conn = http.serve_connection(TokioIo::new(stream), service);
            match tokio::time::timeout(CONNECTION_MAX, conn).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) if e.is_timeout() => {
                    tracing::debug!(%peer, "web: request head not received in time");
                    if let Some(mut s) = spare {
                        use std::io::Write;
                        let _ = s.write_all(TIMEOUT_408.as_bytes());
                    }
                }
                Ok(Err(e)) => tracing::debug!(%peer, error = %e, "web: connection ended"),
                Err(_) => {
                    tracing::debug!(%peer, "web: connection closed after its maximum lifetime")
                }
            }
            drop(slots);
        });
    }
}

const TIMEOUT_408: &str = "HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\ncontent-length: 45\r\nconnection: close\r\n\r\n{\"error\":\"request head not received in time\"}";

/// The stream, and a duplicate handle of its socket (non-blocking, like the original).
fn split_spare(
    stream: tokio::net::TcpStream,
) -> std::io::Result<(tokio::net::TcpStream, Option<std::net::TcpStream>)> {
    let std_stream = stream.into_std()?;
    let spare = std_stream.try_clone().ok();
    Ok((tokio::net::TcpStream::from_std(std_stream)?, spare))
}

/// Over a connection limit: a short `503` and close, without reading.
async fn refuse(mut stream: tokio::net::TcpStream, body: &'static str) {
    let resp = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\ncontent-length: {}\r\nretry-after: 1\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        let _ = stream.write_all(resp.as_bytes()).await;
        let _ = stream.shutdown().await;
    })
    .await;
}
