//! Fuzzes format sniffing plus whichever reader it picks; see `check_read`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| cubecorr_fuzz::check_read(data, None));
