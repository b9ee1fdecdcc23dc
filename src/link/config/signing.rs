//! `[mavlink.signing]`: the MAVLink 2 signing key and how it is read (a
//! private key file, or inline hex for tests and benches), with the key
//! redacted from `Debug`. Split from `config.rs`; its items are re-exported
//! there, so `link::config::SigningToml` and `link::config::read_key_file`
//! are unchanged.

use super::{bad, ConfigValueError};
use serde::{Deserialize, Serialize};

/// `[mavlink.signing]`: MAVLink 2 message signing.
///
/// The key comes from `key_file` (32 raw bytes, or 64 hex digits and an
/// optional newline; the file must not be readable by group or others, as
/// ssh insists for private keys) or, for tests and benches only, inline as
/// `key_hex`. Exactly one of them. The key is never logged: `Debug` redacts it.
#[derive(Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningToml {
    /// The 32-byte secret key as 64 hex digits (MAVProxy's `signing setup
    /// PASSPHRASE` uses SHA-256 of the passphrase). Prefer `key_file`.
    #[serde(default)]
    pub key_hex: Option<String>,
    /// A file holding the key (32 raw bytes or 64 hex digits), mode 0600/0400.
    /// Relative to the configuration file.
    #[serde(default)]
    pub key_file: Option<std::path::PathBuf>,
    /// Our link id in the signature.
    #[serde(default)]
    pub link_id: u8,
    /// Accept unsigned (and MAVLink 1) frames from the autopilot.
    #[serde(default)]
    pub allow_unsigned: bool,
}

impl std::fmt::Debug for SigningToml {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningToml")
            .field("key_hex", &self.key_hex.as_ref().map(|_| "<redacted>"))
            .field("key_file", &self.key_file)
            .field("link_id", &self.link_id)
            .field("allow_unsigned", &self.allow_unsigned)
            .finish()
    }
}

/// 64 hex digits (surrounding white space ignored) as 32 bytes.
fn parse_hex_key(h: &str) -> Option<[u8; 32]> {
    let h = h.trim();
    if h.len() != 64 || !h.is_ascii() {
        return None;
    }
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&h[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(k)
}

/// Read a key file: refused when group/world accessible, or not 32 raw
/// bytes / 64 hex digits. Messages name the file, never its content.
pub fn read_key_file(path: &std::path::Path) -> Result<[u8; 32], ConfigValueError> {
    const KEY: &str = "mavlink.signing.key_file";
    let p = path.display();
    let meta = std::fs::metadata(path).map_err(|e| bad(KEY, format!("{p}: {e}")))?;
    if !meta.is_file() {
        return Err(bad(KEY, format!("{p} is not a regular file")));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(bad(
                KEY,
                format!(
                    "{p} is accessible by group or others (mode {mode:04o}); refusing an unprotected signing key: chmod 600 {p}"
                ),
            ));
        }
    }
    if meta.len() > 4096 {
        return Err(bad(KEY, format!("{p} is too large to be a key")));
    }
    let bytes = std::fs::read(path).map_err(|e| bad(KEY, format!("{p}: {e}")))?;
    if let Ok(k) = <[u8; 32]>::try_from(bytes.as_slice()) {
        // 32 raw bytes, unless they are themselves hex text (cannot be 64 digits).
        return Ok(k);
    }
    std::str::from_utf8(&bytes)
        .ok()
        .and_then(parse_hex_key)
        .ok_or_else(|| {
            bad(
                KEY,
                format!(
                    "{p}: must hold 32 raw bytes or 64 hex digits ({} bytes found)",
                    bytes.len()
                ),
            )
        })
}

impl SigningToml {
    pub fn key(&self) -> Result<[u8; 32], ConfigValueError> {
        match (&self.key_hex, &self.key_file) {
            (Some(h), None) => parse_hex_key(h).ok_or_else(|| {
                bad(
                    "mavlink.signing.key_hex",
                    "must be 64 hex digits (32 bytes)",
                )
            }),
            (None, Some(f)) => read_key_file(f),
            (Some(_), Some(_)) => Err(bad("mavlink.signing", "give key_file or key_hex, not both")),
            (None, None) => Err(bad(
                "mavlink.signing.key_file",
                "missing: the signing key (key_file, or key_hex)",
            )),
        }
    }

    pub fn signing_data(&self) -> Result<mavlink::SigningData, ConfigValueError> {
        Ok(mavlink::SigningData::from_config(
            mavlink::SigningConfig::new(self.key()?, self.link_id, true, self.allow_unsigned),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::config::MavlinkConfig;

    #[test]
    fn signing_key_must_be_64_hex_digits() {
        let ok = SigningToml {
            key_hex: Some("00ff".repeat(16)),
            key_file: None,
            link_id: 2,
            allow_unsigned: false,
        };
        let k = ok.key().unwrap();
        assert_eq!((k[0], k[1], k[31]), (0x00, 0xff, 0xff));
        for bad in ["", "abc", &"zz".repeat(32), &"00".repeat(33)] {
            let s = SigningToml {
                key_hex: Some(bad.to_string()),
                ..ok.clone()
            };
            assert_eq!(s.key().unwrap_err().key, "mavlink.signing.key_hex");
        }
        let cfg = MavlinkConfig {
            signing: Some(SigningToml {
                key_hex: Some("x".into()),
                ..ok.clone()
            }),
            ..MavlinkConfig::default()
        };
        assert_eq!(cfg.validate().unwrap_err().key, "mavlink.signing.key_hex");
        assert!(!format!("{ok:?}").contains("00ff"), "Debug redacts the key");
    }

    #[cfg(unix)]
    #[test]
    fn key_file_must_be_private_and_hold_a_key() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str, content: &[u8], mode: u32| {
            let p = dir.path().join(name);
            std::fs::write(&p, content).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
            SigningToml {
                key_hex: None,
                key_file: Some(p),
                link_id: 0,
                allow_unsigned: false,
            }
        };
        let hex = "ab".repeat(32);
        assert_eq!(
            file("hex", format!("{hex}\n").as_bytes(), 0o600)
                .key()
                .unwrap(),
            [0xab; 32]
        );
        assert_eq!(file("raw", &[7u8; 32], 0o400).key().unwrap(), [7; 32]);
        for (name, mode) in [("g", 0o640), ("o", 0o604), ("w", 0o666)] {
            let e = file(name, hex.as_bytes(), mode).key().unwrap_err();
            assert_eq!(e.key, "mavlink.signing.key_file");
            assert!(
                e.reason.contains("group or others") && e.reason.contains(name),
                "{e}"
            );
            assert!(!e.reason.contains(&hex));
        }
        let e = file("short", b"abcd", 0o600).key().unwrap_err();
        assert!(e.reason.contains("32 raw bytes or 64 hex digits"), "{e}");
        let mut both = file("both", hex.as_bytes(), 0o600);
        both.key_hex = Some(hex.clone());
        assert_eq!(both.key().unwrap_err().key, "mavlink.signing");
        both.key_hex = None;
        both.key_file = None;
        assert_eq!(both.key().unwrap_err().key, "mavlink.signing.key_file");
        let missing = SigningToml {
            key_file: Some(dir.path().join("nope")),
            ..both
        };
        assert_eq!(missing.key().unwrap_err().key, "mavlink.signing.key_file");
    }
}
