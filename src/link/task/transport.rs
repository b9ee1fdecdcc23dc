//! The link's transports, one per URL kind (udpin, udpout, tcpout, tcpin,
//! serial): connecting ([`connect`]), reading frames (cancel-safe) and
//! sending bytes, and which I/O errors are only transient. Split from
//! `task.rs`; the session and the reconnecting supervisor are elsewhere.

use crate::link::framing::{FrameBuffer, FrameCounters, Mode, ReceivedFrame};
use crate::link::url::LinkUrl;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};

type BoxRead = Box<dyn AsyncRead + Unpin + Send>;
type BoxWrite = Box<dyn AsyncWrite + Unpin + Send>;

pub(super) enum Transport {
    Udp {
        sock: UdpSocket,
        peer: Option<SocketAddr>,
        learn_peer: bool,
        /// The framer in datagram mode: one push per datagram.
        frames: FrameBuffer,
    },
    Stream {
        read: BoxRead,
        write: BoxWrite,
        frames: FrameBuffer,
    },
}

impl Transport {
    /// What the framer counted since the last call.
    pub(super) fn take_counters(&mut self) -> FrameCounters {
        match self {
            Transport::Udp { frames, .. } | Transport::Stream { frames, .. } => {
                frames.take_counters()
            }
        }
    }

    /// Send one frame; `Ok(false)` when there is nobody to send it to yet
    /// (udpin before the first frame arrived, an ICMP-unreachable UDP peer).
    pub(super) async fn send(&mut self, bytes: &[u8]) -> std::io::Result<bool> {
        match self {
            Transport::Udp { sock, peer, .. } => {
                let Some(p) = peer else { return Ok(false) };
                match sock.send_to(bytes, *p).await {
                    Ok(_) => Ok(true),
                    // A UDP peer that is not there yet (ICMP unreachable) is not fatal.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(false),
                    Err(e) => Err(e),
                }
            }
            Transport::Stream { write, .. } => {
                write.write_all(bytes).await?;
                write.flush().await?;
                Ok(true)
            }
        }
    }
}

/// Whether an I/O error ends the session (else it is retried in place).
pub(super) fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        TimedOut | Interrupted | WouldBlock | ConnectionRefused
    )
}

pub(super) struct Listener {
    pub(super) tcp: Option<TcpListener>,
}

/// Long by design: one arm per URL kind (udpin, udpout, tcpout, tcpin, serial).
pub(super) async fn connect(
    url: &LinkUrl,
    listener: &mut Listener,
    signing: &Option<Arc<mavlink::SigningData>>,
) -> std::io::Result<(Transport, String)> {
    match url {
        LinkUrl::UdpIn(addr) => {
            let sock = UdpSocket::bind(addr).await?;
            let local = sock.local_addr()?;
            Ok((
                Transport::Udp {
                    sock,
                    peer: None,
                    learn_peer: true,
                    frames: FrameBuffer::with_mode(Mode::Datagram, signing.clone()),
                },
                format!("udpin {local}"),
            ))
        }
        LinkUrl::UdpOut(addr) => {
            let bind: SocketAddr = if addr.is_ipv4() {
                "0.0.0.0:0".parse().expect("addr")
            } else {
                "[::]:0".parse().expect("addr")
            };
            let sock = UdpSocket::bind(bind).await?;
            Ok((
                Transport::Udp {
                    sock,
                    peer: Some(*addr),
                    learn_peer: false,
                    frames: FrameBuffer::with_mode(Mode::Datagram, signing.clone()),
                },
                format!("udpout {addr}"),
            ))
        }
        LinkUrl::TcpOut { host, port } => {
            let s = TcpStream::connect((host.as_str(), *port)).await?;
            s.set_nodelay(true)?;
            let peer = s.peer_addr()?.to_string();
            let (r, w) = s.into_split();
            Ok((
                Transport::Stream {
                    read: Box::new(r),
                    write: Box::new(w),
                    frames: FrameBuffer::with_signing(signing.clone()),
                },
                format!("tcpout {peer}"),
            ))
        }
        LinkUrl::TcpIn(addr) => {
            if listener.tcp.is_none() {
                listener.tcp = Some(TcpListener::bind(addr).await?);
            }
            let l = listener.tcp.as_ref().expect("listener just bound");
            let (s, peer) = l.accept().await?;
            s.set_nodelay(true)?;
            let (r, w) = s.into_split();
            Ok((
                Transport::Stream {
                    read: Box::new(r),
                    write: Box::new(w),
                    frames: FrameBuffer::with_signing(signing.clone()),
                },
                format!("tcpin client {peer}"),
            ))
        }
        LinkUrl::Serial { path, baud } => {
            use tokio_serial::SerialPortBuilderExt;
            let port = tokio_serial::new(path, *baud)
                .open_native_async()
                .map_err(|e| std::io::Error::other(format!("{path}: {e}")))?;
            let (r, w) = tokio::io::split(port);
            Ok((
                Transport::Stream {
                    read: Box::new(r),
                    write: Box::new(w),
                    frames: FrameBuffer::with_signing(signing.clone()),
                },
                format!("serial {path}@{baud}"),
            ))
        }
    }
}

/// Read once from the transport (cancel-safe: no bytes are lost if dropped).
pub(super) async fn read(t: &mut Transport, buf: &mut [u8]) -> std::io::Result<Vec<ReceivedFrame>> {
    match t {
        Transport::Udp {
            sock,
            peer,
            learn_peer,
            frames,
        } => {
            let (n, from) = sock.recv_from(buf).await?;
            if !*learn_peer && Some(from) != *peer {
                return Ok(Vec::new());
            }
            // One datagram is all there is: a candidate running past its
            // end is junk (link::framing::Mode::Datagram).
            let frames = frames.push(&buf[..n]);
            // udpin: the peer is whoever last sent a frame that decoded (and,
            // with signing, verified): a stray or forged datagram cannot
            // redirect the outputs.
            if *learn_peer && !frames.is_empty() {
                *peer = Some(from);
            }
            Ok(frames)
        }
        Transport::Stream { read, frames, .. } => {
            let n = read.read(buf).await?;
            if n == 0 {
                return Err(std::io::ErrorKind::UnexpectedEof.into());
            }
            Ok(frames.push(&buf[..n]))
        }
    }
}
