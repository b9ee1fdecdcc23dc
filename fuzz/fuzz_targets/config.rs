#![no_main]
//! Arbitrary text as a configuration file: parsing and validation (devices
//! not checked) must never panic; an error always names a key or a line.
use libfuzzer_sys::fuzz_target;
use reckon::app::config::{Config, ConfigError};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match Config::from_toml(&text, "fuzz.toml") {
        Ok(c) => {
            if let Err((key, _)) = c.validate(false) {
                assert!(!key.is_empty());
            }
        }
        Err(ConfigError::Invalid { key, reason, .. }) => {
            assert!((!key.is_empty() && key != "(top level)") || reason.contains("(line "));
        }
        Err(ConfigError::Read { .. }) => unreachable!("no file is read"),
    }
});
