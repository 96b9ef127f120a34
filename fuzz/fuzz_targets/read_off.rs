//! Fuzzes the Off reader (format forced): no panic, hang or header-sized allocation; see `check_read`.
#![no_main]
use cubecorr::mesh::io::Format;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| cubecorr_fuzz::check_read(data, Some(Format::Off)));
