#![no_main]
//! cargo fuzz run bx fuzz/corpus/bx

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    clearance_hardware::fuzz_entry::bx(data);
});
