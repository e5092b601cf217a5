//! The `[realtime]` section of the daemon configuration.

use serde::{Deserialize, Serialize};

/// Real-time settings of the control thread: the daemon TOML's `[realtime]` section.
///
/// Every key has a default, so an empty section is valid; unknown keys are rejected.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// SCHED_FIFO priority of the control thread, 1..=99 (default 80).
    pub priority: i32,
    /// CPU to pin the control thread to; absent (default): affinity unchanged.
    pub cpu: Option<usize>,
    /// Control period in s (default 0.001: 1 kHz).
    pub period_s: f64,
    /// Lock all current and future pages with `mlockall` (default true).
    pub lock_memory: bool,
    /// Hold a PM QoS CPU latency request (`/dev/cpu_dma_latency`) for the life of the
    /// process, keeping CPUs out of idle states slower to leave than
    /// `cpu_latency_limit_us` (default true).
    pub limit_cpu_latency: bool,
    /// The CPU wake-up latency limit in µs, 0..=10000 (default 0: no idle state that
    /// takes time to leave; costs power, halves wake-up latency on this project's VM).
    pub cpu_latency_limit_us: u32,
    /// Bytes of the control thread's stack to pre-fault at start-up (default 512 KiB).
    pub prefault_stack_bytes: usize,
    /// Deadlines missed in a row that make a deadline fault (default 2). A cycle that
    /// overran by more than one period counts once for every deadline it skipped.
    pub max_consecutive_overruns: u32,
    /// What a failed start-up gate does (default `refuse`).
    pub on_gate_failure: OnGateFailure,
}

/// Policy for a failed start-up gate (see [`crate::Gate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OnGateFailure {
    /// Refuse to arm: the daemon runs, reports, and never energises the valve.
    Refuse,
    /// Arm anyway, flagged as degraded in every status report (bench use only).
    Degraded,
}

/// A `[realtime]` value that failed validation (the workspace's one validation error).
pub use ehs_invalid::Invalid;

/// Shortest accepted control period, s.
pub const MIN_PERIOD_S: f64 = 1.0e-4;
/// Longest accepted control period, s.
pub const MAX_PERIOD_S: f64 = 1.0;
/// Largest accepted stack pre-fault, bytes.
pub const MAX_PREFAULT_STACK_BYTES: usize = 64 << 20;
/// Largest accepted `cpu_latency_limit_us`.
pub const MAX_CPU_LATENCY_LIMIT_US: u32 = 10_000;
/// Largest accepted `max_consecutive_overruns`.
pub const MAX_CONSECUTIVE_OVERRUNS: u32 = 1000;

impl Default for RtConfig {
    fn default() -> Self {
        Self {
            priority: 80,
            cpu: None,
            period_s: 0.001,
            lock_memory: true,
            limit_cpu_latency: true,
            cpu_latency_limit_us: 0,
            prefault_stack_bytes: 512 << 10,
            max_consecutive_overruns: 2,
            on_gate_failure: OnGateFailure::Refuse,
        }
    }
}

impl RtConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(1..=99).contains(&self.priority) {
            return Err(Invalid::new(
                "priority",
                format!("must be in 1..=99, got {}", self.priority),
            ));
        }
        if let Some(cpu) = self.cpu {
            let max = nix::sched::CpuSet::count();
            if cpu >= max {
                return Err(Invalid::new(
                    "cpu",
                    format!("must be below {max}, got {cpu}"),
                ));
            }
        }
        if !self.period_s.is_finite() || !(MIN_PERIOD_S..=MAX_PERIOD_S).contains(&self.period_s) {
            return Err(Invalid::new(
                "period_s",
                format!(
                    "must be in [{MIN_PERIOD_S:e}, {MAX_PERIOD_S:e}] s, got {:e}",
                    self.period_s
                ),
            ));
        }
        if self.cpu_latency_limit_us > MAX_CPU_LATENCY_LIMIT_US {
            return Err(Invalid::new(
                "cpu_latency_limit_us",
                format!(
                    "must be at most {MAX_CPU_LATENCY_LIMIT_US}, got {}",
                    self.cpu_latency_limit_us
                ),
            ));
        }
        if self.prefault_stack_bytes > MAX_PREFAULT_STACK_BYTES {
            return Err(Invalid::new(
                "prefault_stack_bytes",
                format!(
                    "must be at most {MAX_PREFAULT_STACK_BYTES}, got {}",
                    self.prefault_stack_bytes
                ),
            ));
        }
        if !(1..=MAX_CONSECUTIVE_OVERRUNS).contains(&self.max_consecutive_overruns) {
            return Err(Invalid::new(
                "max_consecutive_overruns",
                format!(
                    "must be in 1..={MAX_CONSECUTIVE_OVERRUNS}, got {}",
                    self.max_consecutive_overruns
                ),
            ));
        }
        Ok(())
    }

    /// The period in whole ns (meaningful once [`RtConfig::validate`] passed).
    pub fn period_ns(&self) -> u64 {
        // Validated range [1e-4, 1] s: the product is in [1e5, 1e9] and exact to 1 ns.
        (self.period_s * 1e9).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<RtConfig, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn empty_section_gives_documented_defaults() {
        let c = parse("").unwrap();
        assert_eq!(c, RtConfig::default());
        assert_eq!(c.priority, 80);
        assert_eq!(c.cpu, None);
        assert_eq!(c.period_ns(), 1_000_000);
        assert!(c.lock_memory);
        assert!(c.limit_cpu_latency);
        assert_eq!(c.cpu_latency_limit_us, 0);
        assert_eq!(c.prefault_stack_bytes, 524_288);
        assert_eq!(c.max_consecutive_overruns, 2);
        assert_eq!(c.on_gate_failure, OnGateFailure::Refuse);
        c.validate().unwrap();
    }

    #[test]
    fn every_key_parses() {
        let c = parse(
            "priority = 90\ncpu = 1\nperiod_s = 0.0005\nlock_memory = false\n\
             limit_cpu_latency = false\ncpu_latency_limit_us = 20\n\
             prefault_stack_bytes = 1048576\nmax_consecutive_overruns = 3\n\
             on_gate_failure = \"degraded\"\n",
        )
        .unwrap();
        assert_eq!(c.priority, 90);
        assert_eq!(c.cpu, Some(1));
        assert_eq!(c.period_ns(), 500_000);
        assert!(!c.lock_memory);
        assert!(!c.limit_cpu_latency);
        assert_eq!(c.cpu_latency_limit_us, 20);
        assert_eq!(c.prefault_stack_bytes, 1 << 20);
        assert_eq!(c.max_consecutive_overruns, 3);
        assert_eq!(c.on_gate_failure, OnGateFailure::Degraded);
        c.validate().unwrap();
    }

    #[test]
    fn unknown_keys_and_policies_are_rejected() {
        let e = parse("prio = 80\n").unwrap_err();
        assert!(e.message().contains("unknown field `prio`"), "{e}");
        let e = parse("on_gate_failure = \"ignore\"\n").unwrap_err();
        assert!(e.message().contains("ignore"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let cases: [(&str, &str); 10] = [
            ("cpu_latency_limit_us = 10001", "cpu_latency_limit_us"),
            ("priority = 0", "priority"),
            ("priority = 100", "priority"),
            ("cpu = 4096", "cpu"),
            ("period_s = 0.0", "period_s"),
            ("period_s = 2.0", "period_s"),
            ("period_s = nan", "period_s"),
            ("prefault_stack_bytes = 1073741824", "prefault_stack_bytes"),
            ("max_consecutive_overruns = 0", "max_consecutive_overruns"),
            (
                "max_consecutive_overruns = 1001",
                "max_consecutive_overruns",
            ),
        ];
        for (text, key) in cases {
            let e = parse(text).unwrap().validate().unwrap_err();
            assert_eq!(e.key, key, "{text}");
            assert!(e.to_string().starts_with(&format!("{key}: must be")), "{e}");
        }
    }

    #[test]
    fn range_limits_are_inclusive() {
        for text in [
            "priority = 1",
            "priority = 99",
            "period_s = 0.0001",
            "period_s = 1.0",
            "max_consecutive_overruns = 1",
            "cpu_latency_limit_us = 10000",
        ] {
            parse(text).unwrap().validate().unwrap();
        }
    }
}
