#![no_main]
//! Fuzz target `raster`: see `tegula::oracle::check_raster` for what is checked.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = tegula::oracle::check_raster(data) {
        panic!("{e}");
    }
});
