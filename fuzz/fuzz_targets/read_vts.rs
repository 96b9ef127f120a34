//! Fuzzes the `.vts` correspondence reader: no panic; what it accepts is 0-based and re-reads the same.
#![no_main]
use cubecorr::mesh::io::read_vts;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(v) = read_vts(data) {
        let text: String = v.iter().map(|i| format!("{}\n", i + 1)).collect();
        assert_eq!(read_vts(text.as_bytes()).expect("re-read"), v);
    }
});
