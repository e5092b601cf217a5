use std::path::Path;

use super::*;

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, Path::new("j.toml"))
}

/// Two joints on the sim backend, `extra_left` and `extra_right` in their tables.
fn two(extra_left: &str, extra_right: &str) -> String {
    format!(
        "[bus]\nbackend = \"sim\"\n\n[[joint]]\nname = \"left\"\nnode_id = 1\n{extra_left}\n\
         [[joint]]\nname = \"right\"\nnode_id = 2\n{extra_right}\n"
    )
}

#[test]
fn without_joint_tables_there_is_one_joint_hip_with_the_top_level_sections() {
    let c = parse("[bus]\ninterface = \"can1\"\n[limits]\ncurrent_max_a = 0.008\n").unwrap();
    let [hip] = c.joints() else {
        panic!("{:?}", c.joints())
    };
    assert_eq!((hip.name.as_str(), hip.node_id), ("hip", 1));
    assert_eq!(hip.interface, "can1");
    assert_eq!(hip.mounting, Mounting::IDENTITY);
    assert_eq!(hip.limits, c.limits);
    assert_eq!(hip.plant, c.plant);
    assert_eq!(hip.controller, c.controller);
    assert_eq!(hip.reference, c.reference);
    assert_eq!(hip.sim, c.sim);
    assert_eq!(c.protocol_for(hip).unwrap(), c.protocol());
    assert_eq!(Config::default().joints(), parse("").unwrap().joints());
}

#[test]
fn joints_keep_their_order_identity_and_mounting() {
    let c = parse(&two(
        "interface = \"can1\"",
        "angle_sign = -1\nangle_offset_rad = 0.1",
    ))
    .unwrap();
    let names: Vec<&str> = c.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["left", "right"]);
    let (left, right) = (&c.joints()[0], &c.joints()[1]);
    assert_eq!(
        (left.interface.as_str(), left.mounting),
        ("can1", Mounting::IDENTITY)
    );
    assert_eq!(right.interface, "can0");
    assert_eq!(right.mounting.angle_sign, -1.0);
    assert_eq!(right.mounting.angle_offset_rad, 0.1);
    assert_eq!(right.limits, c.limits);
    let p = c.protocol_for(right).unwrap();
    assert_eq!(p.node_id(), 2);
    assert_eq!(p, c.protocol().for_node(2).unwrap());
}

#[test]
fn override_tables_change_their_keys_and_keep_the_rest() {
    let c = parse(&format!(
        "[limits]\nvelocity_max_rad_s = 5.0\n[controller.smc]\nK = 2.0\n{}",
        two(
            "",
            "[joint.limits]\nangle_soft_min_deg = -10.0\n[joint.controller.smc]\nphi = 0.3\n\
             [joint.plant]\nJ = 1.2\n[joint.reference]\nphase_offset = 0.5\n\
             [joint.sim]\nstuck_valve_after_s = 3.0"
        )
    ))
    .unwrap();
    let (left, right) = (&c.joints()[0], &c.joints()[1]);
    assert_eq!(left.limits, c.limits);
    assert_eq!(right.limits.angle_soft_min_deg, -10.0);
    assert_eq!(right.limits.velocity_max_rad_s, 5.0);
    assert_eq!(right.controller.smc.phi, 0.3);
    assert_eq!(right.controller.smc.K, 2.0);
    assert_eq!(right.controller.smc.lambda1, c.controller.smc.lambda1);
    assert_eq!(right.plant.J, 1.2);
    assert_eq!(right.plant.Kv, c.plant.Kv);
    assert_eq!(right.reference.phase_offset, 0.5);
    assert_eq!(left.reference.phase_offset, 0.0);
    assert_eq!(right.sim.stuck_valve_after_s, Some(3.0));
    assert_eq!(left.sim.stuck_valve_after_s, None);
    // Unchanged: the top-level sections.
    assert_eq!(c.limits.angle_soft_min_deg, -20.0);
}

/// `text`'s error, which must name `[joint "right"]`, contain `needle` and point at
/// line `line`.
fn refused(text: &str, needle: &str, line: usize) {
    let e = parse(text).unwrap_err();
    assert!(e.reason.starts_with("[joint \"right\"]"), "{e}");
    assert!(e.reason.contains(needle), "{needle}: {e}");
    assert_eq!(e.location.map(|l| l.0), Some(line), "{e}");
}

#[test]
fn keys_common_to_every_joint_are_refused_naming_the_joint_and_the_key() {
    // The right joint's table starts on line 8; its first extra line is 11.
    for (extra, needle, line) in [
        (
            "[joint.controller]\nperiod_s = 0.002",
            "[joint \"right\"] [controller] period_s: cannot differ per joint (one loop, one period)",
            12,
        ),
        (
            "[joint.controller]\nkind = \"pid\"",
            "[controller] kind: cannot differ per joint",
            12,
        ),
        (
            "[joint.plant]\nrated_current = 0.02",
            "[plant] rated_current: cannot differ per joint",
            12,
        ),
        (
            "[joint.bus]\nbitrate = 500000",
            "[joint \"right\"] [bus]: cannot differ per joint (one bus setup; a joint's own \
             interface is its interface key)",
            11,
        ),
        (
            "[joint.safety]\nramp_s = 1.0",
            "[safety]: cannot differ",
            11,
        ),
        (
            "[joint.realtime]\npriority = 50",
            "[realtime]: cannot differ",
            11,
        ),
        (
            "[joint.telemetry]\ncsv_path = \"x\"",
            "[telemetry]: cannot differ",
            11,
        ),
        (
            "[joint.daemon]\nsocket_path = \"x\"",
            "[daemon]: cannot differ",
            11,
        ),
    ] {
        refused(&two("", extra), needle, line);
    }
}

#[test]
fn bad_overrides_are_refused_with_the_joint_the_section_and_the_key() {
    for (extra, needle, line) in [
        (
            "[joint.limits]\nangle_soft_min_deg = -200.0",
            "[joint \"right\"] [limits] angle_soft_min_deg:",
            12,
        ),
        (
            "[joint.limits]\nspeed = 1.0",
            "[limits] speed: unknown field `speed`",
            12,
        ),
        ("[joint.controller.smc]\nK = nan", "[controller] smc.K", 12),
        (
            "[joint.plant]\nJ = \"heavy\"",
            "[joint \"right\"] [plant] J: invalid type: string \"heavy\"",
            12,
        ),
        (
            "[joint.controller.smc]\nK = 2.0\nphi = [1]",
            "[joint \"right\"] [controller] smc.phi: invalid type",
            13,
        ),
        (
            "[joint.reference]\nphase_offset = 1.0",
            "[reference] phase_offset",
            12,
        ),
        (
            "[joint.limits]\ncurrent_max_a = 0.5",
            "[limits] current_max_a: must not exceed",
            12,
        ),
        ("[joint.sim]\nplant_file = \" x\"", "[sim] plant_file", 12),
    ] {
        refused(&two("", extra), needle, line);
    }
    let socketcan = two("", "[joint.sim]\nstuck_valve_after_s = 1.0")
        .replace("backend = \"sim\"", "backend = \"socketcan\"");
    refused(
        &socketcan,
        "[sim] stuck_valve_after_s: only for [bus] backend",
        12,
    );
}

#[test]
fn bad_joint_keys_are_refused_naming_the_joint_and_the_key() {
    for (extra, needle, line) in [
        (
            "angle_sign = 0.5",
            "[joint \"right\"] angle_sign: must be 1 or -1",
            11,
        ),
        ("angle_offset_rad = 4.0", "angle_offset_rad: must be in", 11),
        (
            "interface = \"a/b\"",
            "interface: 'a/b' is not a valid interface name",
            11,
        ),
    ] {
        refused(&two("", extra), needle, line);
    }
    let e = parse(&two("", "").replace("\"right\"", "\"Right\"")).unwrap_err();
    assert!(
        e.reason
            .starts_with("[joint \"Right\"] name: 'Right' is not a joint name"),
        "{e}"
    );
    assert_eq!(e.location.map(|l| l.0), Some(9), "{e}");
    let long = "a".repeat(33);
    let e = parse(&two("", "").replace("\"right\"", &format!("\"{long}\""))).unwrap_err();
    assert!(e.reason.contains("is not a joint name (1 to 32"), "{e}");
    let e = parse(&two("", "").replace("node_id = 2", "node_id = 5")).unwrap_err();
    assert_eq!(
        e.reason,
        "[joint \"right\"] node_id: must be 1 to 4 (the joint node's id), got 5"
    );
    assert_eq!(e.location, Some((10, 11)), "{e}");
    // The parser's own refusals carry the line too.
    let e = parse(&two("", "gain = 1.0")).unwrap_err();
    assert!(
        e.reason
            .starts_with("[joint \"right\"] unknown field `gain`"),
        "{e}"
    );
    assert_eq!(e.location.map(|l| l.0), Some(11), "{e}");
    let e = parse("[[joint]]\nnode_id = 1\n").unwrap_err();
    assert!(e.reason.contains("missing field `name`"), "{e}");
}

#[test]
fn names_and_node_ids_are_unique_and_at_most_four_joints() {
    let e = parse(&two("", "").replace("\"right\"", "\"left\"")).unwrap_err();
    assert_eq!(e.reason, "[joint \"left\"] name: 'left' names two joints");
    assert_eq!(e.location.map(|l| l.0), Some(9), "{e}");
    let e = parse(&two("", "").replace("node_id = 2", "node_id = 1")).unwrap_err();
    assert!(
        e.reason
            .starts_with("[joint \"right\"] node_id: 1 is joint \"left\"'s already"),
        "{e}"
    );
    assert_eq!(e.location.map(|l| l.0), Some(10), "{e}");
    let five: String = (1..=5)
        .map(|n| {
            format!(
                "[[joint]]\nname = \"j{n}\"\nnode_id = {}\ninterface = \"can{n}\"\n",
                n.min(4)
            )
        })
        .collect();
    let e = parse(&format!("[bus]\nbackend = \"sim\"\n{five}")).unwrap_err();
    assert!(
        e.reason
            .starts_with("[joint \"j5\"]: at most 4 [[joint]] tables"),
        "{e}"
    );
}

#[test]
fn the_ids_of_the_joints_on_one_interface_must_not_collide_and_fit_11_bits() {
    let protocol =
        |ids: &str| format!("[bus.protocol]\nrated_current_a = 0.01\n[bus.protocol.ids]\n{ids}\n");
    // Node 2's valve command (0x100 + 0x10) would be node 1's sensor frame.
    let sensor = protocol("sensor = 0x110");
    assert!(parse(&sensor).is_ok(), "one joint alone is fine");
    let e = parse(&format!("{sensor}{}", two("", ""))).unwrap_err();
    assert!(e.reason.starts_with("[bus] bus.ids."), "{e}");
    assert!(
        e.reason.ends_with("(on can0: joints \"left\", \"right\")"),
        "{e}"
    );
    assert_eq!(e.location.map(|l| l.0), Some(3), "{e}");
    // On two interfaces they do not share a bus.
    assert!(parse(&format!("{sensor}{}", two("", "interface = \"can1\""))).is_ok());
    // Node 2's heartbeat would be 0x802.
    let high = protocol("heartbeat_joint = 0x7F2");
    assert!(parse(&high).is_ok());
    let e = parse(&format!("{high}{}", two("", ""))).unwrap_err();
    assert!(e.reason.contains("0x802 of node id 2"), "{e}");
}

#[test]
fn a_plant_file_of_a_joint_is_read_for_that_joint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plant.toml");
    std::fs::write(&path, "[plant]\nJ = 1.3\n").unwrap();
    let text = two(
        "",
        &format!("[joint.sim]\nplant_file = \"{}\"", path.display()),
    );
    let c = parse(&text).unwrap();
    assert_eq!(c.joints()[1].sim.joint_plant(&c.joints()[1].plant).J, 1.3);
    assert_eq!(c.joints()[0].sim.plant, None);
    let missing = two("", "[joint.sim]\nplant_file = \"/nonexistent/p.toml\"");
    let e = parse(&missing).unwrap_err();
    assert!(
        e.reason
            .starts_with("[joint \"right\"] [sim] plant_file: /nonexistent/p.toml"),
        "{e}"
    );
    assert_eq!(e.location, Some((12, 14)), "{e}");
}

#[test]
fn resolve_applies_sections_changed_in_code() {
    let mut c = parse(&two("", "[joint.limits]\ncurrent_max_a = 0.005")).unwrap();
    c.limits.velocity_max_rad_s = 4.0;
    c.resolve().unwrap();
    assert_eq!(c.joints()[0].limits.velocity_max_rad_s, 4.0);
    assert_eq!(c.joints()[1].limits.velocity_max_rad_s, 4.0);
    assert_eq!(c.joints()[1].limits.current_max_a, 0.005);
    c.limits.current_max_a = 0.004;
    c.plant.current_limit = 0.0045;
    let e = c.resolve().unwrap_err();
    assert!(
        e.to_string()
            .starts_with("<config>: [joint \"right\"] [limits] current_max_a"),
        "{e}"
    );
}

#[test]
fn the_bilateral_sim_config_loads_left_then_right_mirrored_half_a_cycle_apart() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join("config/sim-bilateral.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let c = Config::load(&path).unwrap();
    assert_eq!(c.bus.backend, Backend::Sim);
    let [left, right] = c.joints() else {
        panic!("{:?}", c.joints())
    };
    assert_eq!((left.name.as_str(), left.node_id), ("left", 1));
    assert_eq!((right.name.as_str(), right.node_id), ("right", 2));
    assert_eq!(left.reference.phase_offset, 0.0);
    assert_eq!(right.reference.phase_offset, 0.5);
    assert_eq!(left.mounting, Mounting::IDENTITY);
    assert_eq!(right.mounting.angle_sign, -1.0);
    assert_eq!(right.reference.trajectory.to_string(), "gait");
    // The paths the acceptance scripts rewrite, each at the start of a line and not
    // config/sim.toml's.
    let sim = std::fs::read_to_string(root.join("config/sim.toml")).unwrap();
    for key in ["socket_path =", "csv_path =", "black_box_dir ="] {
        let line = |t: &str| t.lines().find(|l| l.starts_with(key)).map(str::to_owned);
        let ours = line(&text).unwrap_or_else(|| panic!("no line starting '{key}'"));
        assert!(ours.contains("bilateral"), "{ours}");
        assert_ne!(Some(ours), line(&sim), "{key}");
    }
    let [load] = &c.bus_loads()[..] else {
        panic!("{:?}", c.bus_loads())
    };
    assert!(load.warning().is_some(), "{load:?}");
}

#[test]
fn the_shipped_configs_commented_joints_load_as_written() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ehsd.toml");
    let shipped = std::fs::read_to_string(path).unwrap();
    let start = shipped.find("# [[joint]]").unwrap();
    let example: String = shipped[start..]
        .lines()
        .map(|l| format!("{}\n", l.trim_start_matches('#').trim_start()))
        .collect();
    let c = parse(&format!("{}{example}", &shipped[..start])).unwrap();
    let names: Vec<&str> = c.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["left", "right"]);
    let right = &c.joints()[1];
    assert_eq!(right.reference.phase_offset, 0.5);
    assert_eq!(right.limits.angle_soft_max_deg, 40.0);
    assert_eq!(right.mounting.angle_sign, -1.0);
}
