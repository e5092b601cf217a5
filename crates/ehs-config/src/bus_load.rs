//! The load the joints put on each CAN interface: every cyclic stream of every joint on
//! it (sensor, valve command, both heartbeats), in frames per second, times the bits of a
//! worst-case classic CAN frame, over `[bus] bitrate`.

use std::fmt::Write as _;

use ehs_protocol::{ProtocolConfig, Stream};

use crate::locate::{locate, locate_joint};
use crate::{Config, JointConfig};

/// Bits on the wire of one frame, worst case: an 8-byte classic CAN frame with an 11-bit
/// ID (98 bits under bit stuffing, up to 24 stuff bits, 13 bits after the CRC).
pub const BITS_PER_FRAME: f64 = 135.0;
/// Above this load (a fraction of the bitrate) an interface gets a warning.
pub const LOAD_WARNING: f64 = 0.50;
/// Above this load (a fraction of the bitrate) the configuration is refused: the bus
/// needs room for retransmissions, e-stops and emergency frames, which are not counted.
pub const LOAD_MAX: f64 = 0.80;

/// The cyclic traffic of the joints on one interface (as `ehsctl status` reports it).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BusLoad {
    /// The SocketCAN interface.
    pub interface: String,
    /// The joints on it, in configuration order.
    pub joints: Vec<String>,
    /// Their frames per second, all streams together.
    pub frames_per_s: f64,
    /// `frames_per_s` × [`BITS_PER_FRAME`] / `bitrate`: a fraction (1.0 = the bus full).
    pub load: f64,
    /// `[bus] bitrate`, bit/s.
    pub bitrate: u32,
}

impl BusLoad {
    /// What the load is, e.g. `can0 (joints "left", "right"): 4200 frames/s, 57 % of
    /// 1000000 bit/s`.
    pub fn describe(&self) -> String {
        format!(
            "{} ({}): {:.0} frames/s, {:.0} % of {} bit/s",
            self.interface,
            self.joint_list(),
            self.frames_per_s,
            self.load * 100.0,
            self.bitrate
        )
    }

    /// `joint "hip"`, `joints "left", "right"`.
    fn joint_list(&self) -> String {
        let mut names = String::new();
        for (i, name) in self.joints.iter().enumerate() {
            let sep = if i == 0 { "" } else { ", " };
            let _ = write!(names, "{sep}\"{name}\"");
        }
        let plural = if self.joints.len() == 1 { "" } else { "s" };
        format!("joint{plural} {names}")
    }

    /// A warning for the log at start if the load is above [`LOAD_WARNING`] (at most
    /// [`LOAD_MAX`]: a configuration above that is not loaded).
    pub fn warning(&self) -> Option<String> {
        (self.load > LOAD_WARNING).then(|| {
            format!(
                "CAN bus load {} is above {:.0} %: little room left for retransmissions \
                 and e-stops ({})",
                self.describe(),
                LOAD_WARNING * 100.0,
                REMEDY
            )
        })
    }

    /// Why the configuration is refused, if the load is above [`LOAD_MAX`].
    pub(crate) fn refusal(&self) -> Option<String> {
        (self.load > LOAD_MAX).then(|| {
            format!(
                "[bus] bitrate: CAN bus load {} is above the {:.0} % allowed ({})",
                self.describe(),
                LOAD_MAX * 100.0,
                REMEDY
            )
        })
    }
}

/// What lowers a bus load.
const REMEDY: &str = "put a joint on a second bus with its [[joint]] interface, raise \
                      [bus] bitrate, or use CAN FD";

/// Frames per second of one joint: every per-node cyclic stream at its protocol period,
/// the valve command at least once per control period (the loop sends one every period).
fn joint_frames_per_s(protocol: &ProtocolConfig, joint: &JointConfig) -> f64 {
    Stream::ALL
        .into_iter()
        .filter(|s| s.is_per_node())
        .filter_map(|s| {
            let hz = 1.0 / protocol.period(s)?.as_secs_f64();
            Some(if s == Stream::ValveCommand {
                hz.max(1.0 / joint.controller.period_s)
            } else {
                hz
            })
        })
        .sum()
}

impl Config {
    /// Checks the joints of every interface together: their CAN IDs and data IDs
    /// ([`ProtocolConfig::validate_nodes`]) and the bus load ([`LOAD_MAX`]).
    pub(crate) fn check_buses(&self, text: &str) -> Result<(), (Option<(usize, usize)>, String)> {
        let protocol = self.protocol();
        for load in self.bus_loads() {
            let on_it = |name: &String| self.joints.iter().position(|j| &j.name == name);
            let indices: Vec<usize> = load.joints.iter().filter_map(on_it).collect();
            let nodes: Vec<u8> = indices.iter().map(|&i| self.joints[i].node_id).collect();
            let last = indices.last().copied().unwrap_or(0);
            if let Err(invalid) = protocol.validate_nodes(&nodes) {
                let at = locate(text, "bus", invalid.key)
                    .filter(|_| invalid.key.starts_with("bus."))
                    .or_else(|| locate_joint(text, last, "joint", "node_id"));
                let on = format!("on {}: {}", load.interface, load.joint_list());
                return Err((at, format!("[bus] {invalid} ({on})")));
            }
            if let Some(reason) = load.refusal() {
                let at = locate_joint(text, last, "joint", "interface")
                    .or_else(|| locate(text, "bus", "bitrate"));
                return Err((at, reason));
            }
        }
        Ok(())
    }

    /// The load of every interface the joints use, in order of first use.
    pub fn bus_loads(&self) -> Vec<BusLoad> {
        let protocol = self.protocol();
        let bitrate = self.bus.bitrate;
        let mut loads: Vec<BusLoad> = Vec::new();
        for joint in self.joints() {
            let frames = joint_frames_per_s(&protocol, joint);
            let load = match loads.iter_mut().find(|l| l.interface == joint.interface) {
                Some(load) => load,
                None => {
                    loads.push(BusLoad {
                        interface: joint.interface.clone(),
                        joints: Vec::new(),
                        frames_per_s: 0.0,
                        load: 0.0,
                        bitrate,
                    });
                    let last = loads.len() - 1;
                    &mut loads[last]
                }
            };
            load.joints.push(joint.name.clone());
            load.frames_per_s += frames;
            load.load = load.frames_per_s * BITS_PER_FRAME / f64::from(bitrate);
        }
        loads
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::ConfigError;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("b.toml"))
    }

    /// `n` joints, joint `i` on `interface(i)`, after `head`.
    fn joints(head: &str, n: u8, interface: impl Fn(u8) -> &'static str) -> String {
        let mut text = format!("[bus]\nbackend = \"sim\"\n{head}\n");
        for i in 1..=n {
            text += &format!(
                "[[joint]]\nname = \"j{i}\"\nnode_id = {i}\ninterface = \"{}\"\n",
                interface(i)
            );
        }
        text
    }

    #[test]
    fn one_joint_at_1_khz_is_2100_frames_a_second_28_percent_of_1_mbit() {
        let c = parse("").unwrap();
        let [load] = &c.bus_loads()[..] else {
            panic!("{:?}", c.bus_loads())
        };
        assert_eq!(load.interface, "can0");
        assert_eq!(load.joints, ["hip"]);
        // Sensor and valve command at 1 kHz, both heartbeats at 50 Hz.
        assert!((load.frames_per_s - 2100.0).abs() < 1e-6, "{load:?}");
        assert!((load.load - 0.2835).abs() < 1e-9, "{load:?}");
        assert_eq!(load.warning(), None);
        assert_eq!(
            load.describe(),
            "can0 (joint \"hip\"): 2100 frames/s, 28 % of 1000000 bit/s"
        );
    }

    #[test]
    fn two_joints_on_one_bus_are_57_percent_and_warned_about() {
        let c = parse(&joints("", 2, |_| "can0")).unwrap();
        let [load] = &c.bus_loads()[..] else {
            panic!("{:?}", c.bus_loads())
        };
        assert_eq!(load.joints, ["j1", "j2"]);
        assert!((load.frames_per_s - 4200.0).abs() < 1e-6, "{load:?}");
        assert!((load.load - 0.567).abs() < 1e-9, "{load:?}");
        let warning = load.warning().unwrap();
        assert!(
            warning.starts_with(
                "CAN bus load can0 (joints \"j1\", \"j2\"): 4200 frames/s, 57 % of 1000000 \
                 bit/s is above 50 %"
            ),
            "{warning}"
        );
        assert!(warning.contains("second bus"), "{warning}");
    }

    #[test]
    fn four_joints_on_one_bus_are_refused_with_the_figure_and_the_remedy() {
        let e = parse(&joints("", 4, |_| "can0")).unwrap_err();
        assert!(
            e.reason.starts_with(
                "[bus] bitrate: CAN bus load can0 (joints \"j1\", \"j2\", \"j3\", \"j4\"): \
                 8400 frames/s, 113 % of 1000000 bit/s is above the 80 % allowed"
            ),
            "{e}"
        );
        for remedy in ["[[joint]] interface", "[bus] bitrate", "CAN FD"] {
            assert!(e.reason.contains(remedy), "{remedy}: {e}");
        }
        // At the interface of the last joint on that bus.
        assert_eq!(e.location.map(|l| l.0), Some(19), "{e}");
        // A lower bitrate refuses even two.
        let e = parse(&joints("bitrate = 500000", 2, |_| "can0")).unwrap_err();
        assert!(
            e.reason.contains("4200 frames/s, 113 % of 500000 bit/s"),
            "{e}"
        );
    }

    #[test]
    fn four_joints_on_two_buses_are_two_loads_in_order_of_first_use() {
        let c = parse(&joints("", 4, |i| if i % 2 == 1 { "can0" } else { "can1" })).unwrap();
        let loads = c.bus_loads();
        let got: Vec<(&str, Vec<&str>)> = loads
            .iter()
            .map(|l| {
                (
                    l.interface.as_str(),
                    l.joints.iter().map(String::as_str).collect(),
                )
            })
            .collect();
        assert_eq!(
            got,
            [("can0", vec!["j1", "j3"]), ("can1", vec!["j2", "j4"])]
        );
        for load in &loads {
            assert!((load.load - 0.567).abs() < 1e-9, "{load:?}");
        }
        // One joint each on four buses: no warning.
        let c = parse(&joints("", 4, |i| {
            ["can0", "can1", "can2", "can3"][usize::from(i) - 1]
        }));
        assert!(c.unwrap().bus_loads().iter().all(|l| l.warning().is_none()));
    }

    #[test]
    fn the_load_follows_the_protocol_timing_and_the_control_period() {
        let c = parse("[bus.protocol]\nrated_current_a = 0.01\n[bus.protocol.timing]\nheartbeat_period_us = 10000\n").unwrap();
        assert!((c.bus_loads()[0].frames_per_s - 2200.0).abs() < 1e-6);
        let c = parse("[controller]\nperiod_s = 0.0005\n[realtime]\nperiod_s = 0.0005\n");
        assert!((c.unwrap().bus_loads()[0].frames_per_s - 3100.0).abs() < 1e-6);
    }

    #[test]
    fn the_bitrate_is_classic_cans() {
        assert_eq!(parse("").unwrap().bus.bitrate, 1_000_000);
        for bad in ["9999", "2000000"] {
            let e = parse(&format!("[bus]\nbitrate = {bad}\n")).unwrap_err();
            assert_eq!(
                e.reason,
                format!("[bus] bitrate: must be in 10000..=1000000 bit/s (classic CAN), got {bad}")
            );
            assert_eq!(e.location.map(|l| l.0), Some(2), "{e}");
        }
        let c = parse("[bus]\nbitrate = 500000\n").unwrap();
        assert!(c.bus_loads()[0].warning().is_some());
    }
}
