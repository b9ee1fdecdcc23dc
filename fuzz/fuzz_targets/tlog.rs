#![no_main]
//! Arbitrary bytes as a tlog: the reader must never panic, never loop, and
//! never return more records than there are bytes.
use libfuzzer_sys::fuzz_target;
use reckon::record::reader::TlogReader;

fuzz_target!(|data: &[u8]| {
    let mut r = TlogReader::new(data);
    let mut n = 0usize;
    while let Ok(Some(rec)) = r.next_record() {
        let _ = rec.payload();
        n += 1;
        assert!(n <= data.len());
    }
});
