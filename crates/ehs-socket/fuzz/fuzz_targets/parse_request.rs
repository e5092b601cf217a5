//! Whatever a client sends, the request parser returns a request or a clear error, never
//! a panic; an accepted request survives a round trip through its own JSON.

#![no_main]

use ehs_socket::Request;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match Request::from_line(data) {
        Ok(request) => {
            let line = serde_json::to_vec(&request).expect("a request serialises");
            assert_eq!(Request::from_line(&line).expect("re-parses"), request);
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
});
