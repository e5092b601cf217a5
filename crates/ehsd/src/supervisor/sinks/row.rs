//! One period as a row of the telemetry CSV and the black box, written with the `csv`
//! crate: the columns and each cell's encoding (its precision, a state by name) are
//! those of the one table of the telemetry's fields (`ehs_telemetry::telemetry_fields!`,
//! `ehs_telemetry::csv_columns`, `CycleRecord::csv_cells`), then the `joint` column: the
//! name of the joint the row is of (one row per joint per period).

use std::fmt::Write as _;
use std::io;

use ehs_loop::telemetry::CycleRecord;

/// The name of the last column: the joint a row is of.
pub const JOINT_COLUMN: &str = "joint";

/// A CSV writer of records (the header comes with the first row).
pub struct RowWriter<W: io::Write> {
    csv: csv::Writer<W>,
    header: bool,
    cell: String,
    /// The joints' names, by the records' `joint` index.
    joints: Vec<String>,
}

impl<W: io::Write> RowWriter<W> {
    /// Rows written to `w`, of the joints named `joints` (in configuration order).
    pub fn new(w: W, joints: Vec<String>) -> Self {
        Self {
            csv: csv::Writer::from_writer(w),
            header: false,
            cell: String::new(),
            joints,
        }
    }

    /// Writes `r` as one row (after the header, before the first).
    pub fn write(&mut self, r: &CycleRecord) -> csv::Result<()> {
        if !self.header {
            self.csv
                .write_record(ehs_telemetry::csv_columns().chain([JOINT_COLUMN]))?;
            self.header = true;
        }
        let mut result = Ok(());
        r.csv_cells(|c| {
            if result.is_ok() {
                self.cell.clear();
                // Writing to a String cannot fail.
                let _ = write!(self.cell, "{c}");
                result = self.csv.write_field(&self.cell);
            }
        });
        result?;
        let joint = self
            .joints
            .get(usize::from(r.joint))
            .map_or("", String::as_str);
        self.csv.write_field(joint)?;
        self.csv.write_record(None::<&[u8]>)
    }

    /// Writes what is buffered.
    pub fn flush(&mut self) -> io::Result<()> {
        self.csv.flush()
    }
}

#[cfg(test)]
mod tests;
