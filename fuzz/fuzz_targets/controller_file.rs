//! MIVIDA LPV controller files (controllers::lpv::controller_file, JSON).
#![no_main]
use controllers::lpv::controller_file::LpvControllerFile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(c) = LpvControllerFile::parse(text, "fuzz.controller.json") {
            // Whatever the reader accepts must write back and read again.
            let json = c.to_json();
            LpvControllerFile::parse(&json, "again.controller.json")
                .expect("written controller parses");
            let _ = c.k_spectral_radius();
        }
    }
});
