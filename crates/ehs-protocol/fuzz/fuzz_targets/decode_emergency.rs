//! Fuzzes decoding and receiver checks of both Emergency streams.
#![no_main]

use ehs_protocol::Stream;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    ehs_protocol_fuzz::run(&[Stream::EmergencyController, Stream::EmergencyJoint], data);
});
