#![no_main]
//! cargo fuzz run kortex_frame fuzz/corpus/kortex_frame

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    clearance_hardware::fuzz_entry::kortex_frame(data);
});
