//! The config parser must turn any input into a config or a located error, never a panic;
//! a rejected input's error must name the file.

#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match ehs_config::Config::parse(text, Path::new("fuzz.toml")) {
        Ok(config) => assert!(config.validate().is_ok()),
        Err(e) => assert!(e.to_string().starts_with("fuzz.toml")),
    }
});
