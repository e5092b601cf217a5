//! The PlotJuggler layouts under docs/plotjuggler: well-formed as PlotJuggler reads them
//! (each splitter's `count` and `sizes` match its children), every curve a field of the
//! stream (live) or of the MCAP telemetry channel (`/telemetry/...`), as the one table
//! of the telemetry's fields lists them (`ehs_telemetry::FIELDS`), the same plots in both.

use std::collections::BTreeSet;

use ehs_telemetry::FIELDS;

const LIVE: &str = include_str!("../../../docs/plotjuggler/ehsd-live.xml");
const MCAP: &str = include_str!("../../../docs/plotjuggler/ehsd-mcap.xml");

/// The curve names of a layout, in order, after checking its splitters.
fn curves(xml: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(xml).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "root");
    assert!(root.children().any(|n| n.has_tag_name("tabbed_widget")));
    for splitter in doc.descendants().filter(|n| n.has_tag_name("DockSplitter")) {
        let count: usize = splitter.attribute("count").unwrap().parse().unwrap();
        let children = splitter
            .children()
            .filter(|n| n.has_tag_name("DockArea") || n.has_tag_name("DockSplitter"))
            .count();
        assert_eq!(children, count);
        let sizes: Vec<f64> = splitter
            .attribute("sizes")
            .unwrap()
            .split(';')
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(sizes.len(), count);
        assert!((sizes.iter().sum::<f64>() - 1.0).abs() < 1e-3);
    }
    doc.descendants()
        .filter(|n| n.has_tag_name("curve"))
        .map(|n| n.attribute("name").unwrap().to_owned())
        .collect()
}

#[test]
fn every_curve_of_the_layouts_is_a_telemetry_field() {
    let fields: BTreeSet<String> = FIELDS.iter().map(|f| format!("/{}", f.name)).collect();
    let live = curves(LIVE);
    for c in &live {
        assert!(fields.contains(c), "{c} is not a field of the stream");
    }
    // The signals that matter are there.
    for c in [
        "/ref_rad",
        "/theta_meas_rad",
        "/error_used_rad",
        "/current_a",
        "/pl_pa",
        "/latency_s",
        "/dead_time_est_s",
        "/flow_gain_est_ratio",
    ] {
        assert!(live.iter().any(|l| l == c), "{c} is not plotted");
    }
    let mcap = curves(MCAP);
    let expected: Vec<String> = live.iter().map(|c| format!("/telemetry{c}")).collect();
    assert_eq!(mcap, expected);
}

const LIVE_BILATERAL: &str = include_str!("../../../docs/plotjuggler/ehsd-live-bilateral.xml");
const MCAP_BILATERAL: &str = include_str!("../../../docs/plotjuggler/ehsd-mcap-bilateral.xml");

#[test]
fn the_bilateral_layouts_plot_every_one_joint_curve_of_each_joint() {
    // config/sim-bilateral.toml's joints; the stream prefixes each joint's keys with its
    // name, the recording has a channel per joint (docs/joints.md).
    let one = curves(LIVE);
    let per_joint = |f: &dyn Fn(&str, &str) -> String| -> Vec<String> {
        ["left", "right"]
            .iter()
            .flat_map(|j| one.iter().map(move |c| f(j, &c[1..])))
            .collect()
    };
    assert_eq!(
        curves(LIVE_BILATERAL),
        per_joint(&|j, c| format!("/{j}.{c}"))
    );
    assert_eq!(
        curves(MCAP_BILATERAL),
        per_joint(&|j, c| format!("/joint/{j}/telemetry/{c}"))
    );
}
