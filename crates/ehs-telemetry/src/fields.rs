//! The telemetry's fields, declared once: [`telemetry_fields!`](crate::telemetry_fields)
//! holds one row per field (its name, type, unit and doc, where its value comes from,
//! and its encoding in each output), and every output is generated from it:
//!
//! * the MCAP and UDP message [`Telemetry`](crate::Telemetry) and its JSON schema (the
//!   row's name, type and doc; its message encoding: `req` always there, `opt` absent
//!   where the source has no value);
//! * the telemetry CSV's columns and cells (`csv (column = cell)`; `-`: not in the CSV):
//!   [`CSV_COLUMNS`](crate::CSV_COLUMNS) and the record's `csv_cells`;
//! * the `ehsctl telemetry` line [`TelemetryLine`](crate::TelemetryLine) and its columns
//!   (`line (position key: type = value, decimals, width, alignment)`; `-`: not on it):
//!   [`LINE_COLUMNS`](crate::LINE_COLUMNS);
//! * [`FIELDS`](crate::FIELDS): name, unit and doc of every field, which the PlotJuggler
//!   layouts' test checks the layouts' curves against.
//!
//! Where a value comes from: `rec |r| ...` from the control thread's record
//! (`ehs_loop::telemetry::CycleRecord`, expanded there by
//! [`record_outputs!`](crate::record_outputs)), `est |e| ...` from the [`Estimates`]
//! (`crate::Estimates`) in it (also the offline simulation's, by
//! `Telemetry::set_estimates`), `sim |_| ()` only the offline simulation's (absent on
//! the daemon).
//!
//! Adding a column is one row here (and, if its value is new, the record's field that
//! holds it):
//!
//! ```text
//!     /// Valve spool position, relative to its stroke.
//!     spool_ratio: f64 ["1"]
//!         rec |r| r.spool_ratio,
//!         opt |v| finite(v),
//!         csv (spool_ratio = |v| Cell::Fixed(v, 4)),
//!         line -;
//! ```
//!
//! [`Estimates`]: crate::Estimates

use std::fmt;

/// One cell of the telemetry CSV, written as it always was: integers in full, a fixed
/// number of decimals (`NaN` as `NaN`), the shortest exact form, or a name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// A count or a code.
    Int(u64),
    /// A number with this many decimals.
    Fixed(f64, usize),
    /// A number in the shortest form that reads back exactly.
    Shortest(f64),
    /// A name (a state, an estimate), possibly empty.
    Text(&'static str),
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Int(n) => write!(f, "{n}"),
            Self::Fixed(x, decimals) => write!(f, "{x:.decimals$}"),
            Self::Shortest(x) => write!(f, "{x}"),
            Self::Text(s) => f.write_str(s),
        }
    }
}

/// A field of the telemetry, as [`FIELDS`](crate::FIELDS) lists it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    /// Its key in the MCAP and UDP messages, e.g. `theta_meas_rad`.
    pub name: &'static str,
    /// Its unit (SI), `1` for a ratio, `count` or `code`.
    pub unit: &'static str,
    /// What it is (the first line of its doc).
    pub doc: &'static str,
    /// Its column in the telemetry CSV, if it has one.
    pub csv: Option<&'static str>,
    /// Its key in the `ehsctl telemetry` line, if it is on it.
    pub line: Option<&'static str>,
}

/// A column of the `ehsctl telemetry` line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineColumn {
    /// Its key (the JSON key and the column's title).
    pub name: &'static str,
    /// Decimals a number is printed with.
    pub decimals: usize,
    /// Width of the column, characters.
    pub width: usize,
    /// Whether it is left-aligned (a name) rather than right-aligned (a number).
    pub left: bool,
}

/// One value of the `ehsctl telemetry` line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LineValue {
    /// A number in the line's unit.
    Num(f64),
    /// A name.
    Text(&'static str),
}

/// The table of the telemetry's fields (see the module's doc): calls `$callback!` with
/// `[$args] rows`. The callbacks are this crate's; [`record_outputs!`](crate::record_outputs)
/// is the one for the control thread's record.
#[macro_export]
macro_rules! telemetry_fields {
    ($callback:path $(, $($args:tt)*)?) => { $callback! { [$($($args)*)?]
        /// Period number since the start of the run.
        cycle: u64 ["count"]
            rec |r| r.cycle,
            req |v| v,
            csv (cycle = |v| Cell::Int(v)),
            line -;
        /// Time of the period since the start of the run, s: the daemon's control clock
        /// (simulated time on the sim backend), or the offline simulation's time.
        t_s: f64 ["s"]
            rec |r| r.t_s,
            req |v| v,
            csv (t_s = |v| Cell::Fixed(v, 6)),
            line (0 t_s: f64 = |v| v, 3, 9, right);
        /// Safety state: 0 disabled, 1 arming, 2 armed, 3 running, 4 holding, 5 stopping,
        /// 6 faulted, 7 e-stopped (by name in the CSV and on the `ehsctl telemetry` line).
        state_code: u8 ["code"]
            rec |r| r.state,
            opt |v| Some(v.code()),
            csv (state = |v| Cell::Text(v.name())),
            line (1 state: StateCode = |v| v, 0, 10, left);
        /// Latched fault code (0: none; 101.. as `E101`..).
        fault_code: u16 ["code"]
            rec |r| r.fault_code,
            opt |v| Some(v),
            csv (fault_code = |v| Cell::Int(u64::from(v))),
            line -;
        /// Measured angle, delayed by the plant's dead time, rad.
        theta_meas_rad: f64 ["rad"]
            rec |r| r.theta_meas_rad,
            opt |v| finite(v),
            csv (theta_meas_rad = |v| Cell::Fixed(v, 7)),
            line (2 theta_deg: f64 = |v| v.to_degrees(), 3, 10, right);
        /// True joint angle (simulated joints only), rad.
        theta_true_rad: f64 ["rad"]
            rec |r| r.theta_true_rad,
            opt |v| finite(v),
            csv (theta_true_rad = |v| Cell::Fixed(v, 7)),
            line -;
        /// Angle the control law acted on (the Smith predictor's), rad.
        theta_used_rad: f64 ["rad"]
            rec |r| r.theta_used_rad,
            opt |v| finite(v),
            csv (theta_used_rad = |v| Cell::Fixed(v, 7)),
            line -;
        /// Reference angle, rad.
        ref_rad: f64 ["rad"]
            rec |r| r.ref_rad,
            opt |v| finite(v),
            csv (ref_rad = |v| Cell::Fixed(v, 7)),
            line (3 ref_deg: f64 = |v| v.to_degrees(), 3, 10, right);
        /// Tracking error, true angle minus reference (simulated joints only), rad.
        error_rad: f64 ["rad"]
            rec |r| r.theta_true_rad - r.ref_rad,
            opt |v| finite(v),
            csv -,
            line -;
        /// The law's tracking error, angle acted on minus reference, rad.
        error_used_rad: f64 ["rad"]
            rec |r| r.theta_used_rad - r.ref_rad,
            opt |v| finite(v),
            csv -,
            line -;
        /// Valve current commanded (applied, in the offline simulation), A.
        current_a: f64 ["A"]
            rec |r| r.current_a,
            opt |v| finite(v),
            csv (current_a = |v| Cell::Fixed(v, 9)),
            line (4 current_ma: f64 = |v| v * 1e3, 2, 11, right);
        /// Measured load pressure, Pa.
        pl_pa: f64 ["Pa"]
            rec |r| r.pl_pa,
            opt |v| finite(v),
            csv (pl_pa = |v| Cell::Fixed(v, 0)),
            line (5 pl_mpa: f64 = |v| v * 1e-6, 3, 8, right);
        /// True load pressure (simulated joints only), Pa.
        pl_true_pa: f64 ["Pa"]
            sim |_v| (),
            opt |v| finite(v),
            csv -,
            line -;
        /// External torque applied to the simulated joint, N m.
        disturbance_nm: f64 ["N m"]
            sim |_v| (),
            opt |v| finite(v),
            csv -,
            line -;
        /// Smith predictor divergence, measured minus model, rad.
        divergence_rad: f64 ["rad"]
            rec |r| r.divergence_rad,
            opt |v| finite(v),
            csv (divergence_rad = |v| Cell::Fixed(v, 7)),
            line (8 divergence_deg: f64 = |v| v.to_degrees(), 4, 15, right);
        /// Age of the newest valid sensor frame, s.
        sensor_age_s: f64 ["s"]
            rec |r| r.sensor_age_s,
            opt |v| finite(v),
            csv (sensor_age_s = |v| Cell::Fixed(v, 6)),
            line -;
        /// Wake-up latency of the control thread in this period, s.
        latency_s: f64 ["s"]
            rec |r| r.latency_s,
            opt |v| finite(v),
            csv (latency_s = |v| Cell::Fixed(v, 9)),
            line (6 latency_us: f64 = |v| v * 1e6, 1, 11, right);
        /// Execution time of the previous period, s.
        exec_s: f64 ["s"]
            rec |r| r.exec_s,
            opt |v| finite(v),
            csv (exec_s = |v| Cell::Fixed(v, 9)),
            line (7 exec_us: f64 = |v| v * 1e6, 1, 8, right);
        /// Periods that overran their deadline since the start.
        overruns: u64 ["count"]
            rec |r| r.overruns,
            opt |v| Some(v),
            csv (overruns = |v| Cell::Int(v)),
            line -;
        /// Deadlines missed since the last on-time period.
        consecutive_missed: u32 ["count"]
            rec |r| r.consecutive_missed,
            opt |v| Some(v),
            csv (consecutive_missed = |v| Cell::Int(u64::from(v))),
            line -;
        /// Received frames that failed the end-to-end check so far.
        rejected_frames: u32 ["count"]
            rec |r| r.rejected_frames,
            opt |v| Some(v),
            csv (rejected_frames = |v| Cell::Int(u64::from(v))),
            line -;
        /// The value that tripped the latched fault (SI units or a ratio).
        fault_value: f64 ["SI"]
            rec |r| r.fault_value,
            opt |v| finite(v),
            csv (fault_value = |v| Cell::Shortest(v)),
            line -;
        /// Online estimate: the dead time the predictor compensates, s.
        dead_time_est_s: f64 ["s"]
            est |e| e.dead_time_s,
            opt |v| finite(v),
            csv (dead_time_est_s = |v| Cell::Fixed(v, 6)),
            line (9 dead_time_est_s: f64 = |v| v, 3, 16, right);
        /// Online estimate: flow gain relative to the model's (1: as configured).
        flow_gain_est_ratio: f64 ["1"]
            est |e| e.flow_gain_ratio,
            opt |v| finite(v),
            csv (flow_gain_est_ratio = |v| Cell::Fixed(v, 5)),
            line -;
        /// Online estimate: supply pressure, Pa.
        supply_est_pa: f64 ["Pa"]
            est |e| e.supply_pa,
            opt |v| finite(v),
            csv (supply_est_pa = |v| Cell::Fixed(v, 0)),
            line -;
        /// Online estimate: inertia, kg m^2.
        inertia_est_kg_m2: f64 ["kg m^2"]
            est |e| e.inertia_kg_m2,
            opt |v| finite(v),
            csv (inertia_est_kg_m2 = |v| Cell::Fixed(v, 5)),
            line -;
        /// Online estimate: damping, N m s/rad.
        damping_est_nm_s_rad: f64 ["N m s/rad"]
            est |e| e.damping_nm_s_rad,
            opt |v| finite(v),
            csv (damping_est_nm_s_rad = |v| Cell::Fixed(v, 4)),
            line -;
        /// Online estimate: gravity torque amplitude, N m.
        gravity_torque_est_nm: f64 ["N m"]
            est |e| e.gravity_torque_nm,
            opt |v| finite(v),
            csv (gravity_torque_est_nm = |v| Cell::Fixed(v, 4)),
            line -;
        /// Online estimate: constant external torque, N m.
        external_torque_est_nm: f64 ["N m"]
            est |e| e.external_torque_nm,
            opt |v| finite(v),
            csv (external_torque_est_nm = |v| Cell::Fixed(v, 4)),
            line -;
        /// 1 while the dead-time estimate sits at an end of its search span, else 0
        /// (absent for a law that does not estimate).
        dead_time_at_limit: u8 ["1"]
            est |e| (e.estimating(), e.dead_time_at_limit),
            opt |v| v.0.then_some(u8::from(v.1)),
            csv (dead_time_at_limit = |v| Cell::Int(u64::from(v.1))),
            line -;
        /// The estimate outside its plausible range: 0 none, 1 flow gain, 2 supply, 3
        /// inertia (by name in the CSV, empty for none).
        implausible_code: u8 ["code"]
            est |e| (e.estimating(), e.implausible),
            opt |v| v.0.then_some(Implausible::code_of(v.1)),
            csv (implausible = |v| Cell::Text(v.1.map_or("", Implausible::name))),
            line -;
        /// That estimate relative to the model's.
        implausible_ratio: f64 ["1"]
            est |e| e.implausible.map_or(f64::NAN, Implausible::ratio),
            opt |v| finite(v),
            csv (implausible_ratio = |v| Cell::Fixed(v, 4)),
            line -;
    } };
}

/// A row's value from its source (`rec`: the record `$s`, `est`: its estimates).
#[doc(hidden)]
#[macro_export]
macro_rules! __telemetry_raw {
    ($s:tt, rec |$b:ident| $val:expr) => {{
        let $b = $s;
        $val
    }};
    ($s:tt, est |$b:ident| $val:expr) => {{
        let $b = &$s.estimates;
        $val
    }};
}

/// A row's message value from the record `$s` (`sim` rows: absent).
#[doc(hidden)]
#[macro_export]
macro_rules! __telemetry_msg {
    ($s:tt, sim |$b:ident| $val:expr, opt |$mv:ident| $msg:expr) => {
        None
    };
    ($s:tt, $src:ident |$b:ident| $val:expr, $req:ident |$mv:ident| $msg:expr) => {{
        let $mv = $crate::__telemetry_raw!($s, $src | $b | $val);
        $msg
    }};
}

/// A row's CSV cell from the record `$s`, given to `$cell` (nothing for `-`).
#[doc(hidden)]
#[macro_export]
macro_rules! __telemetry_csv_cell {
    ($s:tt, $cell:ident, $src:ident |$b:ident| $val:expr, -) => {};
    ($s:tt, $cell:ident, $src:ident |$b:ident| $val:expr,
        ($col:ident = |$cv:ident| $enc:expr)) => {{
        let $cv = $crate::__telemetry_raw!($s, $src | $b | $val);
        $cell($enc);
    }};
}

/// A row's value on the `ehsctl telemetry` line from the record `$s` (nothing for `-`).
#[doc(hidden)]
#[macro_export]
macro_rules! __telemetry_line_set {
    ($s:tt, $line:ident, $src:ident |$b:ident| $val:expr, -) => {};
    ($s:tt, $line:ident, $src:ident |$b:ident| $val:expr,
        ($pos:literal $key:ident : $ty:ident = |$lv:ident| $enc:expr, $($fmt:tt)*)) => {{
        let $lv = $crate::__telemetry_raw!($s, $src | $b | $val);
        $line.$key = $enc;
    }};
}

/// The [`telemetry_fields!`](crate::telemetry_fields) callback for the control thread's
/// record type (`[Type]`, with the fields the rows' `rec |r|` read and `estimates`):
/// generates its `message()` (the [`Telemetry`](crate::Telemetry) message),
/// `csv_cells(f)` (the CSV row, a cell at a time, in the order of
/// [`csv_columns`](crate::csv_columns)) and `line()` (the
/// [`TelemetryLine`](crate::TelemetryLine)).
#[macro_export]
macro_rules! record_outputs {
    ([$record:ty] $(
        $(#[doc = $doc:literal])*
        $name:ident : $ty:ty [$unit:literal]
            $src:ident |$b:ident| $val:expr,
            $req:ident |$mv:ident| $msg:expr,
            csv $csv:tt,
            line $line:tt;
    )*) => {
        const _: () = {
            #[allow(unused_imports)]
            use $crate::{Cell, Implausible, StateCode, Telemetry, TelemetryLine, finite};

            impl $record {
                /// This record as the telemetry message of the recording and the stream
                /// (`ehs_telemetry::telemetry_fields!`).
                pub fn message(&self) -> Telemetry {
                    Telemetry {
                        $($name: $crate::__telemetry_msg!(self, $src |$b| $val, $req |$mv| $msg),)*
                    }
                }

                /// This record's cells of the telemetry CSV, in the columns' order
                /// (`ehs_telemetry::csv_columns`), each given to `cell`.
                pub fn csv_cells(&self, mut cell: impl FnMut(Cell)) {
                    $($crate::__telemetry_csv_cell!(self, cell, $src |$b| $val, $csv);)*
                }

                /// This record as the `ehsctl telemetry` line.
                pub fn line(&self) -> TelemetryLine {
                    let mut line = TelemetryLine::default();
                    $($crate::__telemetry_line_set!(self, line, $src |$b| $val, $line);)*
                    line
                }
            }
        };
    };
}
