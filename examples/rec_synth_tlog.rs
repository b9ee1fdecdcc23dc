//! Write a synthetic mission tlog, recorded the way `reckon run` records
//! (`tests/support/synth.rs`): `cargo run --example rec_synth_tlog -- OUT.tlog [DIVES]`.

use reckon::link::config::MavlinkConfig;
use reckon::nav::NavConfig;
#[path = "../tests/support/synth.rs"]
mod synth;
use synth::{live_run, Mission};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: rec_synth_tlog OUT.tlog [DIVES]"))?;
    let dives: u32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(2);
    let mission = Mission {
        dives,
        ..Default::default()
    };
    let (events, records) = live_run(
        &mission,
        NavConfig::default(),
        MavlinkConfig::default(),
        Vec::new(),
    );
    let mut bytes = Vec::new();
    for (t, f) in &records {
        bytes.extend_from_slice(&t.to_be_bytes());
        bytes.extend_from_slice(f);
    }
    std::fs::write(&out, bytes)?;
    eprintln!(
        "{out}: {} records, {} navigator events",
        records.len(),
        events.len()
    );
    Ok(())
}
