#![no_main]
//! Line noise: arbitrary bytes (line ends removed) glued before a valid
//! sentence of each line family, split at a data-chosen point, never change
//! what the sentence decodes to: nothing rejected, every junk byte counted.
//! (Not `auto`: junk may itself hold a valid PD0 ensemble, which `auto`
//! rightly locks onto.)
use libfuzzer_sys::fuzz_target;
use reckon::sensors::{build_decoder, Decoded, DecoderOptions, Format, Rejects};

const SENTENCES: [(Format, &str); 5] = [
    (Format::WlSerial, "wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0*d2\r\n"),
    (Format::Nmea, "$HEHDT,116.581,T*25\r\n"),
    (Format::Pd6, ":BS,  +100,  +500,   -20,A\r\n"),
    (
        Format::Pnorbt,
        "$PNORBT7,1452244916.7508,1.234,-1.234,0.1234,0.1234,0.1234,12.34,23.45,23.45,23.45,23.45*39\r\n",
    ),
    (
        Format::Cerulean,
        "$DVPDL,160401000,100000,0.000000,-0.000000,-0.000000,0.000,-0.000,-0.000,0*55\r\n",
    ),
];

fn decode(format: Format, bytes: &[u8], cut: usize) -> (Vec<Decoded>, Rejects) {
    let mut d = build_decoder(format, &DecoderOptions::default());
    let mut out = Vec::new();
    let cut = cut.min(bytes.len());
    d.push_into(&bytes[..cut], 1, &mut out);
    d.push_into(&bytes[cut..], 1, &mut out);
    d.flush(&mut out);
    (out, d.rejects())
}

fuzz_target!(|data: &[u8]| {
    let cut = data.first().map_or(0, |b| usize::from(*b) * 8);
    let junk: Vec<u8> = data
        .iter()
        .copied()
        .filter(|b| *b != b'\n' && *b != b'\r')
        .collect();
    for (format, sentence) in SENTENCES {
        let (want, _) = decode(format, sentence.as_bytes(), 0);
        assert!(!want.is_empty());
        let mut bytes = junk.clone();
        bytes.extend(sentence.as_bytes());
        let (got, r) = decode(format, &bytes, cut);
        assert_eq!(got, want, "{format:?}");
        assert_eq!(r.total(), 0, "{format:?}: {r:?}");
        assert_eq!(r.junk_bytes, junk.len() as u64, "{format:?}");
    }
});
