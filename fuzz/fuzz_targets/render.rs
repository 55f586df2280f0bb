#![no_main]
//! Fuzz target `render`: see `tegula::oracle::check_render` for what is checked.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = tegula::oracle::check_render(data) {
        panic!("{e}");
    }
});
