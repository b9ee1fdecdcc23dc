#![no_main]
//! Arbitrary bytes, split at a data-chosen point, must never panic and
//! must not produce more items than there are bytes.
use libfuzzer_sys::fuzz_target;
use reckon::sensors::{build_decoder, DecoderOptions, Format};

fuzz_target!(|data: &[u8]| {
    let cut = data.first().map_or(0, |b| usize::from(*b)).min(data.len());
    for format in [Format::WlJson] {
        let mut d = build_decoder(format, &DecoderOptions::default());
        let mut out = Vec::new();
        d.push_into(&data[..cut], 1, &mut out);
        d.push_into(&data[cut..], 2, &mut out);
        d.flush(&mut out);
        assert!(out.len() <= data.len());
    }
});
