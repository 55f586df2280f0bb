#![no_main]
//! Fuzz target `clip`: see `tegula::oracle::check_clip` for what is checked.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = tegula::oracle::check_clip(data) {
        panic!("{e}");
    }
});
