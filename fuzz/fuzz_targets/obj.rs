#![no_main]
//! Fuzz target `obj`: see `tegula::oracle::check_obj` for what is checked.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = tegula::oracle::check_obj(data) {
        panic!("{e}");
    }
});
