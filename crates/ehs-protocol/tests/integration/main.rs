//! Integration tests of ehs-protocol (one test binary).

mod bitflip;
mod cantools;
mod common;
mod config;
mod dbc;
mod dbc_render;
mod nodes;
mod receiver;
mod roundtrip;
mod tolerance;
