//! Recordings read back: with the `mcap` crate's reader (every message with its schema
//! and times, the chunks, attachments and metadata), cut short (killed while writing, cut
//! at any byte), and with the reference Python reader.

mod cut_short;
mod python_reader;
mod read_back;
mod run;
