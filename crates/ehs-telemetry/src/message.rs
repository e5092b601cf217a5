//! What the table of fields ([`telemetry_fields!`](crate::telemetry_fields)) generates in
//! this crate: the message [`Telemetry`], the `ehsctl telemetry` line [`TelemetryLine`],
//! the list [`FIELDS`], the CSV's [`csv_columns`] and the line's [`LINE_COLUMNS`].

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{
    Estimates, Field, Implausible, LineColumn, LineValue, StateCode, finite, nan, nan_if_null,
};

/// The struct [`Telemetry`] from the rows `{ [docs] name type req|opt }`.
macro_rules! telemetry_struct {
    ([$($acc:tt)*]) => {
        /// One control period, as the MCAP recording (`/telemetry`) and the UDP stream
        /// carry it: flat and numeric only (state and implausible estimate as numeric
        /// codes), so that PlotJuggler plots it as it comes. `cycle` and `t_s` are always
        /// there; every other field only where its source has it (absent, never NaN).
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
        pub struct Telemetry { $($acc)* }
    };
    ([$($acc:tt)*] { [$($doc:literal)*] $name:ident $ty:ty, req } $($rest:tt)*) => {
        telemetry_struct! { [$($acc)* $(#[doc = $doc])* pub $name: $ty,] $($rest)* }
    };
    ([$($acc:tt)*] { [$($doc:literal)*] $name:ident $ty:ty, opt } $($rest:tt)*) => {
        telemetry_struct! { [$($acc)*
            $(#[doc = $doc])*
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub $name: Option<$ty>,
        ] $($rest)* }
    };
}

/// The struct [`TelemetryLine`] from the rows `{ name line-spec }`.
macro_rules! line_struct {
    ([$($acc:tt)*]) => {
        /// One telemetry sample as `ehsctl telemetry` streams it: a bare JSON object per
        /// line (no `ok` field), in display units. Unavailable measurements are NaN,
        /// carried as JSON `null`; a key an older daemon does not send reads as NaN.
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
        pub struct TelemetryLine { $($acc)* }
    };
    ([$($acc:tt)*] { $name:ident - } $($rest:tt)*) => {
        line_struct! { [$($acc)*] $($rest)* }
    };
    ([$($acc:tt)*] { $name:ident ($pos:literal $key:ident : f64 = $($spec:tt)*) } $($rest:tt)*) => {
        line_struct! { [$($acc)*
            #[doc = concat!("The telemetry's `", stringify!($name), "` in the unit of this key.")]
            #[serde(default = "nan", deserialize_with = "nan_if_null")]
            pub $key: f64,
        ] $($rest)* }
    };
    ([$($acc:tt)*] { $name:ident ($pos:literal $key:ident : $ty:ident = $($spec:tt)*) } $($rest:tt)*) => {
        line_struct! { [$($acc)*
            #[doc = concat!("The telemetry's `", stringify!($name), "`, by name.")]
            pub $key: $ty,
        ] $($rest)* }
    };
}

/// A row's CSV column name, if any.
macro_rules! csv_name {
    (-) => {
        None
    };
    (($col:ident = $($enc:tt)*)) => {
        Some(stringify!($col))
    };
}

/// A row's line column, if any, with its position.
macro_rules! line_column {
    (-) => {
        None::<(usize, LineColumn)>
    };
    (($pos:literal $key:ident : $ty:ident = |$lv:ident| $enc:expr, $dec:literal, $width:literal, $align:ident)) => {
        Some((
            $pos,
            LineColumn {
                name: stringify!($key),
                decimals: $dec,
                width: $width,
                left: line_column!(@left $align),
            },
        ))
    };
    (@count -) => {
        0
    };
    (@count $spec:tt) => {
        1
    };
    (@left left) => {
        true
    };
    (@left right) => {
        false
    };
}

/// A row's value on the line, pushed to `$out` with its position (nothing for `-`).
macro_rules! line_value {
    ($s:ident, $out:ident, -) => {};
    ($s:ident, $out:ident, ($pos:literal $key:ident : $($spec:tt)*)) => {
        $out[$pos] = LineValue::from($s.$key);
    };
}

/// Sets an `est` row of the message from the estimates `$e` (nothing for the others).
macro_rules! set_estimate {
    ($t:ident, $e:ident, $name:ident, est |$b:ident| $val:expr, |$mv:ident| $msg:expr) => {
        $t.$name = {
            let $mv = {
                let $b = $e;
                $val
            };
            $msg
        };
    };
    ($t:ident, $e:ident, $name:ident, $src:ident |$b:ident| $val:expr, |$mv:ident| $msg:expr) => {};
}

/// The [`telemetry_fields!`](crate::telemetry_fields) callback of this crate.
macro_rules! define {
    ([] $(
        $(#[doc = $doc:literal])*
        $name:ident : $ty:ty [$unit:literal]
            $src:ident |$b:ident| $val:expr,
            $req:ident |$mv:ident| $msg:expr,
            csv $csv:tt,
            line $line:tt;
    )*) => {
        telemetry_struct! { [] $({ [$($doc)*] $name $ty, $req })* }
        line_struct! { [] $({ $name $line })* }

        /// Every field of the telemetry, in the table's order (the CSV's columns'):
        /// the message's key, unit and doc, its CSV column and its line key.
        pub const FIELDS: &[Field] = &[$(Field {
            name: stringify!($name),
            unit: $unit,
            doc: concat!($($doc, "\n"),*).trim_ascii(),
            csv: csv_name!($csv),
            line: match line_column!($line) {
                Some((_, c)) => Some(c.name),
                None => None,
            },
        },)*];

        /// Columns of the `ehsctl telemetry` line.
        pub const LINE_LEN: usize = 0 $(+ line_column!(@count $line))*;

        /// The `ehsctl telemetry` line's columns, in their order.
        pub const LINE_COLUMNS: [LineColumn; LINE_LEN] = {
            let mut columns = [LineColumn { name: "", decimals: 0, width: 0, left: false }; LINE_LEN];
            $(if let Some((pos, c)) = line_column!($line) {
                columns[pos] = c;
            })*
            columns
        };

        impl Telemetry {
            /// Sets the estimates' fields from `e` (the offline simulation's periods).
            pub fn set_estimates(&mut self, e: &Estimates) {
                $(set_estimate!(self, e, $name, $src |$b| $val, |$mv| $msg);)*
            }
        }

        impl TelemetryLine {
            /// The line's values, in the order of [`LINE_COLUMNS`].
            pub fn values(&self) -> [LineValue; LINE_LEN] {
                let mut out = [LineValue::Num(f64::NAN); LINE_LEN];
                $(line_value!(self, out, $line);)*
                out
            }
        }
    };
}

crate::telemetry_fields!(define);

/// The telemetry CSV's columns, in order (its header).
pub fn csv_columns() -> impl Iterator<Item = &'static str> {
    FIELDS.iter().filter_map(|f| f.csv)
}

impl From<f64> for LineValue {
    fn from(x: f64) -> Self {
        Self::Num(x)
    }
}

impl From<StateCode> for LineValue {
    fn from(s: StateCode) -> Self {
        Self::Text(s.name())
    }
}
