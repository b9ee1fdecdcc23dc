//! Fake serial devices on pseudo-terminals.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};
use tokio::io::unix::AsyncFd;

/// A fake serial device: the master side of a raw pty; reckon opens the
/// slave (`slave_path`, or a symlink made with [`PtyDevice::link_as`]).
///
/// The master is non-blocking, so a full buffer (reckon not reading yet)
/// never stalls the writer: [`PtyDevice::send`] then drops bytes, as a UART
/// with nobody listening would. Both fds are close-on-exec: `openpty(3)`
/// does not set it, and without it every reckon started later would hold
/// this master open, so dropping the device would never look like an unplug.
pub struct PtyDevice {
    master: File,
    slave: OwnedFd,
    pub slave_path: PathBuf,
}

fn set_nonblocking(fd: RawFd) {
    use nix::fcntl::{fcntl, FcntlArg, OFlag};
    let fl = fcntl(fd, FcntlArg::F_GETFL).expect("F_GETFL");
    fcntl(
        fd,
        FcntlArg::F_SETFL(OFlag::from_bits_truncate(fl) | OFlag::O_NONBLOCK),
    )
    .expect("F_SETFL");
}

fn set_cloexec(fd: RawFd) {
    use nix::fcntl::{fcntl, FcntlArg, FdFlag};
    fcntl(fd, FcntlArg::F_SETFD(FdFlag::FD_CLOEXEC)).expect("F_SETFD");
}

impl PtyDevice {
    pub fn new() -> PtyDevice {
        use nix::sys::termios;
        let pty = nix::pty::openpty(None, None).expect("openpty");
        let mut t = termios::tcgetattr(&pty.slave).expect("tcgetattr");
        termios::cfmakeraw(&mut t);
        termios::tcsetattr(&pty.slave, termios::SetArg::TCSANOW, &t).expect("tcsetattr");
        let slave_path = nix::unistd::ttyname(&pty.slave).expect("ttyname");
        set_nonblocking(pty.master.as_raw_fd());
        for fd in [pty.master.as_raw_fd(), pty.slave.as_raw_fd()] {
            set_cloexec(fd);
        }
        PtyDevice {
            master: File::from(pty.master),
            slave: pty.slave,
            slave_path,
        }
    }

    /// Point the symlink `link` at this device (replacing an old one), as
    /// udev does for `/dev/serial/by-id/...` when a device enumerates.
    pub fn link_as(&self, link: &Path) {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&self.slave_path, link).expect("symlink");
    }

    /// Write what a sensor sends; bytes that do not fit are dropped.
    pub fn send(&self, bytes: &[u8]) {
        let _ = (&self.master).write_all(bytes);
    }

    /// Write all of `bytes` or fail: for tests that count every byte.
    pub fn send_all(&self, bytes: &[u8]) {
        (&self.master)
            .write_all(bytes)
            .expect("write to the pty master");
    }

    /// The slave as a child's stdin, stdout or stderr: that stream of the
    /// child is then a terminal.
    pub fn slave_stdio(&self) -> std::process::Stdio {
        std::process::Stdio::from(self.slave.try_clone().expect("dup the pty slave"))
    }

    /// Everything readable on the master now (what was written to the slave).
    pub fn read_available(&self) -> Vec<u8> {
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        loop {
            match (&self.master).read(&mut buf) {
                Ok(0) => break,
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // WouldBlock: drained. (EIO would mean no slave is open, but
                // this device holds one.)
                Err(_) => break,
            }
        }
        got
    }

    /// The device with a tokio-readable master (needs a tokio runtime), for
    /// tests that read what reckon wrote to the port.
    pub fn into_async(self) -> AsyncPtyDevice {
        // `AsyncFd::new` is deprecated for types that may not own their fd;
        // a `File` does (and `register` would need `unsafe`).
        #[allow(deprecated)]
        let master = AsyncFd::new(self.master).expect("register the pty master");
        AsyncPtyDevice {
            master,
            _slave: self.slave,
            slave_path: self.slave_path,
        }
    }
}

impl Default for PtyDevice {
    fn default() -> Self {
        PtyDevice::new()
    }
}

/// A [`PtyDevice`] whose master is read through tokio.
pub struct AsyncPtyDevice {
    master: AsyncFd<File>,
    _slave: OwnedFd,
    pub slave_path: PathBuf,
}

impl AsyncPtyDevice {
    pub fn new() -> AsyncPtyDevice {
        PtyDevice::new().into_async()
    }

    /// See [`PtyDevice::link_as`].
    pub fn link_as(&self, link: &Path) {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&self.slave_path, link).expect("symlink");
    }

    /// Write all of `bytes` or fail.
    pub fn send_all(&self, bytes: &[u8]) {
        self.master
            .get_ref()
            .write_all(bytes)
            .expect("write to the pty master");
    }

    /// Read until `want` bytes arrived (bound it with a timeout).
    pub async fn read_exactly(&self, want: usize) -> Vec<u8> {
        let mut got = Vec::new();
        while got.len() < want {
            let mut guard = self.master.readable().await.expect("pty readable");
            let mut buf = [0u8; 256];
            match guard.try_io(|f| f.get_ref().read(&mut buf)) {
                Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
                Ok(Err(e)) => panic!("master read: {e}"),
                Err(_would_block) => continue,
            }
        }
        got
    }
}
