#![no_main]
//! cargo fuzz run ndi_csv fuzz/corpus/ndi_csv

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    clearance_hardware::fuzz_entry::ndi_csv(data);
});
