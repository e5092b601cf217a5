//! Faults of the valve itself, for tests of the controller's fault detection: they act on
//! what the plant integrates, not on the node's transmissions ([`crate::faults`]).

use std::time::Duration;

use ehs_model::Plant;

/// The valve faults to inject; the default injects none. Times are node time (since the
/// node started). The node reports nothing about them (no status bit, no emergency): a
/// controller must notice them from the joint's behaviour, as on a real rig.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ValveFaults {
    /// From this time on the flow has the opposite sign of the commanded current: a
    /// miswired coil or a valve mounted the wrong way round. The plant sees `-u`.
    pub reversed_after: Option<Duration>,
    /// From this time on the spool stays at the opening it had then, whatever is
    /// commanded, zero current, deadman and e-stop included: a jammed spool. Applied
    /// after `reversed_after` (a reversed valve that jams stays at its reversed opening).
    pub stuck_after: Option<Duration>,
}

/// What the injected valve faults do now.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ValveFaultStatus {
    /// The reversal is in force.
    pub reversed: bool,
    /// The spool is stuck at this opening, m.
    pub stuck_opening_m: Option<f64>,
}

/// Applies [`ValveFaults`] to the commanded current: the current the plant integrates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ValveFaultInjector {
    cfg: ValveFaults,
    status: ValveFaultStatus,
    stuck_current_a: f64,
}

impl ValveFaultInjector {
    pub(crate) fn new(cfg: ValveFaults) -> Self {
        Self {
            cfg,
            status: ValveFaultStatus::default(),
            stuck_current_a: 0.0,
        }
    }

    pub(crate) fn status(&self) -> ValveFaultStatus {
        self.status
    }

    /// The current that drives `plant`'s spool over the step starting at node time `t`
    /// when `commanded_a` is commanded. A stuck spool is held by the current whose
    /// steady opening is the frozen one (`x_v / Kv`): without the valve lag that is the
    /// last current applied (saturated), with it the lag's input that keeps `x_v` still.
    pub(crate) fn current_a(&mut self, t: Duration, commanded_a: f64, plant: &Plant) -> f64 {
        let after = |onset: Option<Duration>| onset.is_some_and(|onset| t >= onset);
        if after(self.cfg.stuck_after) {
            if self.status.stuck_opening_m.is_none() {
                let opening_m = plant.state().xv_m;
                self.status.stuck_opening_m = Some(opening_m);
                self.stuck_current_a = opening_m / plant.coeffs().kv;
            }
            return self.stuck_current_a;
        }
        self.status.reversed = after(self.cfg.reversed_after);
        if self.status.reversed {
            -commanded_a
        } else {
            commanded_a
        }
    }
}
