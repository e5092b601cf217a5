//! Both hips in one daemon on the sim backend (`config/sim-bilateral.toml`), on the
//! simulated joints' time: the gait on both, half a cycle apart; a stuck valve on one
//! joint stops both in the same period, with the joint named in every fault; the bus
//! load of four joints on one bus is refused.

mod rig;

use std::path::{Path, PathBuf};

use ehs_socket::{Request, Response};
use rig::process::{Daemon, shipped, timed};

/// `config/sim-bilateral.toml` as shipped, its files in `dir`, with `left_sim` lines in
/// the left joint's `[joint.sim]`; written to `dir/ehsd.toml`.
fn bilateral(dir: &Path, left_sim: &str) -> PathBuf {
    let text = std::fs::read_to_string(shipped("sim-bilateral.toml")).expect("shipped");
    let mut out = String::new();
    let mut joints = 0;
    for line in text.lines() {
        // The left joint's tables end where the second joint's begin.
        if line == "[[joint]]" {
            joints += 1;
            if joints == 2 && !left_sim.is_empty() {
                out.push_str(&format!("[joint.sim]\n{left_sim}\n"));
            }
        }
        let line = match line.split_once(" =").map(|(k, _)| k) {
            Some("socket_path") => format!("socket_path = \"{}/ehsd.sock\"", dir.display()),
            Some("csv_path") => format!("csv_path = \"{}/telemetry.csv\"", dir.display()),
            Some("black_box_dir") => format!("black_box_dir = \"{}/blackbox\"", dir.display()),
            _ => line.to_owned(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    assert_eq!(joints, 2, "config/sim-bilateral.toml changed");
    let path = dir.join("ehsd.toml");
    std::fs::write(&path, out).expect("config");
    path
}

/// The telemetry CSV's rows: each row's cells by column name.
fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut reader = csv::Reader::from_path(dir.join("telemetry.csv")).expect("csv");
    let header = reader.headers().expect("header").clone();
    reader
        .records()
        .map(|r| {
            let r = r.expect("row");
            header
                .iter()
                .map(String::from)
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn both_hips_track_the_gait_half_a_cycle_apart() {
    let dir = tempfile::tempdir().unwrap();
    let (code, summary, log) = timed(&bilateral(dir.path(), ""), 4.0);
    assert_eq!(code, Some(0), "{log}");
    assert_eq!(summary["final_state"], "disabled", "{summary}");
    assert_eq!(summary["faults"].as_array().unwrap().len(), 0, "{summary}");
    let joints = summary["joints"].as_array().unwrap();
    let names: Vec<&str> = joints.iter().map(|j| j["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["left", "right"]);
    for j in joints {
        let rmse = j["rmse_deg"].as_f64().unwrap();
        assert!(rmse < 0.005, "{j}");
        assert_eq!(j["final_state"], "disabled");
    }
    assert!(
        summary["command_skew_us"]["max"].as_f64().is_some(),
        "{summary}"
    );
    assert!(log.contains("57 %"), "the bus load warning: {log}");
    // One row per joint per period; the right hip's reference half a gait cycle (1 s)
    // after the left's, in joint coordinates (its sensor is mirrored).
    let rows = rows(dir.path());
    let reference = |joint: &str, cycle: &str| -> f64 {
        rows.iter()
            .find(|r| r["joint"] == joint && r["cycle"] == cycle)
            .map(|r| r["ref_rad"].parse().unwrap())
            .unwrap()
    };
    for (a, b) in [("2000", "2500"), ("2300", "2800"), ("2500", "3000")] {
        assert!(
            (reference("left", a) - reference("right", b)).abs() < 1e-9,
            "{a} {b}"
        );
    }
    let left = rows.iter().filter(|r| r["joint"] == "left").count();
    assert_eq!(left, rows.len() / 2);
}

#[test]
fn a_stuck_valve_on_one_hip_stops_both_in_the_same_period() {
    let dir = tempfile::tempdir().unwrap();
    let (code, summary, log) = timed(&bilateral(dir.path(), "stuck_valve_after_s = 3.0"), 10.0);
    assert_eq!(code, Some(3), "{log}");
    assert_eq!(summary["final_state"], "faulted", "{summary}");
    let faults = summary["faults"].as_array().unwrap();
    let left = faults.iter().find(|f| f["joint"] == "left").expect("left");
    let right = faults
        .iter()
        .find(|f| f["joint"] == "right")
        .expect("right");
    assert_ne!(left["code"], 502, "the left joint stops for its own fault");
    // The right joint for the left's, as strict as the left's category: the stuck valve
    // trips the estimator (E204, category 0: E502) or, at another gait phase, a limit
    // (category 1: E501), the phase depending on when the arming ended.
    let code = right["code"].as_u64().unwrap();
    assert!(
        [501, 502].contains(&code),
        "the right joint for the left's: {summary}"
    );
    // In the telemetry: the right joint leaves `running` in the period the left does,
    // and both currents are zero from there on.
    let rows = rows(dir.path());
    let left_cycle = |joint: &str| {
        let mut running = false;
        rows.iter()
            .filter(|r| r["joint"] == joint)
            .find(|r| {
                let was = running;
                running = r["state"] == "running";
                was && !running
            })
            .map(|r| r["cycle"].parse::<u64>().unwrap())
            .expect("left running")
    };
    assert_eq!(left_cycle("left"), left_cycle("right"));
    let stop = left_cycle("left");
    let energised = rows
        .iter()
        .filter(|r| r["cycle"].parse::<u64>().unwrap() > stop + 100)
        .filter(|r| r["current_a"].parse::<f64>().unwrap() != 0.0)
        .count();
    assert_eq!(energised, 0, "both valves at zero within the ramp");
    assert!(log.contains("joint=\"right\""), "{log}");
    assert!(
        log.contains(": joint \"left\" stopped"),
        "E502 names the faulted joint: {log}"
    );
    // One black box for the stop, with both joints' rows.
    let boxes: Vec<_> = std::fs::read_dir(dir.path().join("blackbox"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    let text = std::fs::read_to_string(&boxes[0]).unwrap();
    assert!(text.contains(",left\n") && text.contains(",right\n"));
}

#[test]
fn four_joints_on_one_bus_are_refused_with_the_load() {
    let dir = tempfile::tempdir().unwrap();
    let path = bilateral(dir.path(), "");
    let text = std::fs::read_to_string(&path).unwrap()
        + "[[joint]]\nname = \"knee_l\"\nnode_id = 3\n[[joint]]\nname = \"knee_r\"\nnode_id = 4\n";
    std::fs::write(&path, text).unwrap();
    let (code, _, log) = timed(&path, 1.0);
    assert_eq!(code, Some(78), "{log}");
    assert!(log.contains("113 %") && log.contains("interface"), "{log}");
}

#[test]
fn an_upload_is_one_joints_path_and_names_its_joint() {
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(&bilateral(dir.path(), ""), dir.path().join("ehsd.sock"));
    let upload = |joint: Option<&str>| Request::UploadTrajectory {
        name: "swing.csv".into(),
        csv: "time_s,angle_rad\n0,0\n1,0.05\n2,0\n".into(),
        joint: joint.map(str::to_owned),
    };
    let refused = |r: Response| match r {
        Response::Error(e) => e,
        other => panic!("accepted: {other:?}"),
    };
    assert_eq!(
        refused(daemon.request(upload(None))),
        "an uploaded trajectory is one joint's path and ehsd drives 2 joints (left, right): \
         give --joint NAME"
    );
    assert_eq!(
        refused(daemon.request(upload(Some("knee")))),
        "no joint 'knee' (joints: left, right)"
    );
    daemon.ok(upload(Some("right")));
    let status = daemon.status();
    let trajectories: Vec<(&str, &str)> = status
        .joints
        .iter()
        .map(|j| (j.name.as_str(), j.trajectory.as_str()))
        .collect();
    assert_eq!(trajectories, [("left", "gait"), ("right", "swing.csv")]);
    // The bus load of the two joints on their one bus, as the start-up log gave it.
    assert_eq!(status.buses.len(), 1, "{:?}", status.buses);
    assert_eq!(status.buses[0].joints, ["left", "right"]);
    assert!((status.buses[0].load - 4200.0 * 135.0 / 1e6).abs() < 1e-9);
    // A built-in trajectory without a joint is every joint's.
    daemon.ok(Request::Trajectory {
        name: "sine".into(),
        joint: None,
    });
    let status = daemon.status();
    assert!(
        status.joints.iter().all(|j| j.trajectory == "sine"),
        "{status:?}"
    );
    assert!(daemon.terminate().success());
}
