//! The start-up report and its gate: may the control thread arm?

use serde::Serialize;

use crate::apply::{Policy, RtReport, Scheduling, Step};
use crate::config::OnGateFailure;
use crate::probe::{SystemInfo, cpu_list_contains};

/// Everything known about the real-time set-up at start-up: the machine and what
/// [`crate::apply_current_thread`] achieved on the control thread.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StartupReport {
    /// The machine and process.
    pub system: SystemInfo,
    /// The control thread.
    pub thread: RtReport,
}

/// The verdict of the start-up gate.
///
/// Failures are set-ups under which the 1 kHz loop cannot be trusted to keep its
/// deadlines: SCHED_FIFO not in effect, memory not locked, the requested CPU or stack
/// pre-fault not achieved. A missing PREEMPT_RT kernel is only a warning, so that
/// development and CI machines can run the loop (on this project's PREEMPT_DYNAMIC VM
/// its typical latency matches cyclictest's), but worst-case latency is then not
/// bounded, so the exoskeleton itself must run PREEMPT_RT (docs/realtime.md).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Gate {
    /// Why the gate fails; empty: it passes.
    pub failures: Vec<String>,
    /// What is not as it should be on the target hardware but does not fail the gate.
    pub warnings: Vec<String>,
}

/// What the daemon may do after the gate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmDecision {
    /// The gate passed.
    Arm,
    /// The gate failed and the policy is `degraded`: arm, flagged as degraded.
    ArmDegraded,
    /// The gate failed and the policy is `refuse`: never energise the valve.
    Refuse,
}

impl Gate {
    /// Whether no check failed.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// The decision under `policy`.
    pub fn decision(&self, policy: OnGateFailure) -> ArmDecision {
        match (self.passed(), policy) {
            (true, _) => ArmDecision::Arm,
            (false, OnGateFailure::Degraded) => ArmDecision::ArmDegraded,
            (false, OnGateFailure::Refuse) => ArmDecision::Refuse,
        }
    }
}

impl StartupReport {
    /// Probes the machine (see [`SystemInfo::probe`]) and pairs it with `thread`. Call it
    /// on the control thread, after [`crate::apply_current_thread`]: the cgroup read is
    /// the calling thread's.
    pub fn collect(thread: RtReport) -> Self {
        Self {
            system: SystemInfo::probe(),
            thread,
        }
    }

    /// Evaluates the start-up gate.
    pub fn gate(&self) -> Gate {
        let mut gate = Gate::default();
        self.check_scheduling(&mut gate);
        self.check_memory(&mut gate);
        self.check_cpu(&mut gate);
        if let Step::Failed { error, .. } = &self.thread.prefault_stack {
            gate.failures
                .push(format!("stack pre-fault failed: {error}"));
        }
        self.check_kernel(&mut gate);
        gate
    }

    fn check_scheduling(&self, gate: &mut Gate) {
        let t = &self.thread;
        let wanted = Scheduling {
            policy: Policy::Fifo,
            priority: t.requested_priority,
        };
        if let Step::Failed { errno, error } = &t.scheduling {
            let mut reason = format!("SCHED_FIFO not set: {error}");
            if *errno == Some(libc::EPERM) {
                reason.push_str(&self.eperm_hint());
            }
            gate.failures.push(reason);
        } else if t.effective != Some(wanted) {
            gate.failures.push(format!(
                "SCHED_FIFO not in effect: the kernel reports {}, expected {}",
                t.effective.map_or("nothing".to_owned(), |s| s.to_string()),
                wanted
            ));
        }
        if self.system.sched_rt_runtime_us == Some(-1) {
            gate.warnings.push(
                "RT throttling is off (sched_rt_runtime_us = -1): a runaway RT thread can \
                 starve the whole machine"
                    .to_owned(),
            );
        }
    }

    /// Why SCHED_FIFO was refused, from what the probe saw.
    fn eperm_hint(&self) -> String {
        let s = &self.system;
        if let Some(cg) = &s.cpu_cgroup {
            if cg.rt_runtime_us == Some(0) {
                return format!(
                    "; the thread's cpu cgroup {} has cpu.rt_runtime_us = 0 \
                     (RT group scheduling): grant it a budget or boot with \
                     rt_group_sched=0, see docs/realtime.md",
                    cg.path
                );
            }
            if cg.version == 2 && cg.path != "/" && s.cmdline.rt_group_sched.is_none() {
                return format!(
                    "; if the kernel has CONFIG_RT_GROUP_SCHED, cgroup v2 gives the cpu \
                     cgroup {} no RT budget: boot with rt_group_sched=0, see docs/realtime.md",
                    cg.path
                );
            }
        }
        let rtprio = s
            .rlimit_rtprio
            .map_or("unknown".to_owned(), |l| fmt_limit(l.soft, ""));
        format!("; RLIMIT_RTPRIO is {rtprio}: raise it (LimitRTPRIO=) or grant CAP_SYS_NICE")
    }

    fn check_memory(&self, gate: &mut Gate) {
        match &self.thread.lock_memory {
            Step::Done => {
                if self.system.locked_memory_kib == Some(0) {
                    gate.failures
                        .push("mlockall succeeded but VmLck is 0 kB".to_owned());
                }
            }
            Step::NotRequested => gate.warnings.push(
                "memory locking disabled by configuration (lock_memory = false): page \
                 faults can stall the loop"
                    .to_owned(),
            ),
            Step::Failed { error, .. } => {
                let limit = self
                    .system
                    .rlimit_memlock_bytes
                    .map_or("unknown".to_owned(), |l| fmt_limit(l.soft, " bytes"));
                gate.failures.push(format!(
                    "memory not locked: {error}; RLIMIT_MEMLOCK is {limit} \
                     (LimitMEMLOCK=infinity or CAP_IPC_LOCK)"
                ));
            }
        }
        if let Step::Failed { error, .. } = &self.thread.cpu_latency {
            gate.warnings.push(format!(
                "no PM QoS CPU latency limit ({error}): idle-state exit latency adds to \
                 every wake-up"
            ));
        }
        if let Step::Failed { error, .. } = &self.thread.malloc_tuning {
            gate.warnings.push(format!(
                "heap trimming not disabled ({error}): freed memory may be returned to \
                 the kernel and faulted in again"
            ));
        }
    }

    fn check_cpu(&self, gate: &mut Gate) {
        let t = &self.thread;
        let Some(cpu) = t.requested_cpu else {
            return;
        };
        if let Step::Failed { error, .. } = &t.affinity {
            gate.failures
                .push(format!("not pinned to cpu {cpu}: {error}"));
        } else if t.effective_cpus != [cpu] {
            gate.failures.push(format!(
                "not pinned to cpu {cpu}: the kernel reports cpus {:?}",
                t.effective_cpus
            ));
        }
        let c = &self.system.cmdline;
        if !c
            .isolcpus
            .as_deref()
            .is_some_and(|l| cpu_list_contains(l, cpu))
        {
            gate.warnings.push(format!(
                "cpu {cpu} is not isolated (isolcpus={})",
                c.isolcpus.as_deref().unwrap_or("")
            ));
        }
    }

    fn check_kernel(&self, gate: &mut Gate) {
        let s = &self.system;
        if !s.preempt_rt {
            gate.warnings.push(format!(
                "kernel {} is not PREEMPT_RT ({}): worst-case latency is not bounded",
                s.kernel_release, s.kernel_version
            ));
        }
        let slow: Vec<String> = s
            .governors
            .iter()
            .filter(|g| g.governor != "performance")
            .map(|g| format!("cpu{} {}", g.cpu, g.governor))
            .collect();
        if !slow.is_empty() {
            gate.warnings.push(format!(
                "cpufreq governor is not performance: {}",
                slow.join(", ")
            ));
        }
    }
}

mod text;

use text::fmt_limit;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::probe::{CpuCgroup, CpuGovernor, KernelCmdline, Rlimit};

    /// A healthy PREEMPT_RT machine and a fully applied thread pinned to cpu 1.
    fn good() -> StartupReport {
        StartupReport {
            system: SystemInfo {
                kernel_release: "6.12.0-rt-amd64".into(),
                kernel_version: "#1 SMP PREEMPT_RT Debian 6.12.0-1".into(),
                preempt_rt: true,
                rlimit_rtprio: Some(Rlimit {
                    soft: Some(95),
                    hard: Some(95),
                }),
                rlimit_memlock_bytes: Some(Rlimit {
                    soft: None,
                    hard: None,
                }),
                locked_memory_kib: Some(4096),
                cpu_latency_limit_us: Some(0),
                governors: vec![CpuGovernor {
                    cpu: 1,
                    governor: "performance".into(),
                }],
                sched_rt_runtime_us: Some(950_000),
                sched_rt_period_us: Some(1_000_000),
                cpu_cgroup: Some(CpuCgroup {
                    version: 2,
                    path: "/system.slice/ehsd.service".into(),
                    rt_runtime_us: None,
                }),
                cmdline: KernelCmdline {
                    isolcpus: Some("nohz,domain,1".into()),
                    ..KernelCmdline::default()
                },
            },
            thread: RtReport {
                requested_priority: 80,
                requested_cpu: Some(1),
                requested_prefault_stack_bytes: 512 << 10,
                malloc_tuning: Step::Done,
                lock_memory: Step::Done,
                requested_cpu_latency_limit_us: Some(0),
                cpu_latency: Step::Done,
                affinity: Step::Done,
                prefault_stack: Step::Done,
                scheduling: Step::Done,
                effective: Some(Scheduling {
                    policy: Policy::Fifo,
                    priority: 80,
                }),
                effective_cpus: vec![1],
            },
        }
    }

    fn eperm() -> Step {
        Step::Failed {
            errno: Some(libc::EPERM),
            error: "pthread_setschedparam(SCHED_FIFO): EPERM: Operation not permitted".into(),
        }
    }

    #[test]
    fn a_good_set_up_passes_without_warnings() {
        let g = good().gate();
        assert_eq!(g, Gate::default(), "{g}");
        assert_eq!(g.decision(OnGateFailure::Refuse), ArmDecision::Arm);
    }

    #[test]
    fn missing_preempt_rt_is_only_a_warning() {
        let mut r = good();
        r.system.preempt_rt = false;
        let g = r.gate();
        assert!(g.passed());
        assert_eq!(g.warnings.len(), 1);
        assert!(g.warnings[0].contains("not PREEMPT_RT"), "{g}");
    }

    #[test]
    fn fifo_refused_in_a_cgroup_without_rt_budget_fails_with_the_reason() {
        let mut r = good();
        r.thread.scheduling = eperm();
        r.thread.effective = Some(Scheduling {
            policy: Policy::Other,
            priority: 0,
        });
        r.system.cpu_cgroup = Some(CpuCgroup {
            version: 1,
            path: "/system.slice/ehsd.service".into(),
            rt_runtime_us: Some(0),
        });
        let g = r.gate();
        assert_eq!(g.failures.len(), 1, "{g}");
        assert!(g.failures[0].starts_with("SCHED_FIFO not set: pthread_setschedparam"));
        assert!(g.failures[0].contains("/system.slice/ehsd.service has cpu.rt_runtime_us = 0"));
        assert_eq!(g.decision(OnGateFailure::Refuse), ArmDecision::Refuse);
        assert_eq!(
            g.decision(OnGateFailure::Degraded),
            ArmDecision::ArmDegraded
        );
    }

    #[test]
    fn fifo_refused_without_a_cgroup_cause_points_at_the_rlimit() {
        let mut r = good();
        r.thread.scheduling = eperm();
        r.system.cpu_cgroup = None;
        r.system.rlimit_rtprio = Some(Rlimit {
            soft: Some(0),
            hard: Some(0),
        });
        let g = r.gate();
        assert!(g.failures[0].contains("RLIMIT_RTPRIO is 0"), "{g}");
    }

    #[test]
    fn a_policy_that_did_not_stick_fails() {
        let mut r = good();
        r.thread.effective = Some(Scheduling {
            policy: Policy::Fifo,
            priority: 50,
        });
        let g = r.gate();
        assert_eq!(
            g.failures,
            vec![
                "SCHED_FIFO not in effect: the kernel reports SCHED_FIFO priority 50, \
                 expected SCHED_FIFO priority 80"
                    .to_owned()
            ]
        );
    }

    #[test]
    fn memory_failures_and_disabled_locking() {
        let mut r = good();
        r.thread.lock_memory = Step::Failed {
            errno: Some(libc::ENOMEM),
            error: "mlockall: ENOMEM: Out of memory".into(),
        };
        r.system.rlimit_memlock_bytes = Some(Rlimit {
            soft: Some(8 << 20),
            hard: Some(8 << 20),
        });
        let g = r.gate();
        assert!(
            g.failures[0].contains("RLIMIT_MEMLOCK is 8388608 bytes"),
            "{g}"
        );

        let mut r = good();
        r.system.locked_memory_kib = Some(0);
        assert!(r.gate().failures[0].contains("VmLck is 0 kB"));

        let mut r = good();
        r.thread.lock_memory = Step::NotRequested;
        let g = r.gate();
        assert!(g.passed());
        assert!(g.warnings[0].contains("lock_memory = false"), "{g}");
    }

    #[test]
    fn affinity_prefault_and_tuning_checks() {
        let mut r = good();
        r.thread.effective_cpus = vec![0, 1];
        r.thread.prefault_stack = Step::Failed {
            errno: None,
            error: "only 100 bytes".into(),
        };
        r.thread.malloc_tuning = Step::Failed {
            errno: None,
            error: "mallopt refused".into(),
        };
        r.thread.cpu_latency = Step::Failed {
            errno: Some(libc::EACCES),
            error: "open /dev/cpu_dma_latency: Permission denied (os error 13)".into(),
        };
        r.system.cmdline.isolcpus = None;
        r.system.governors[0].governor = "powersave".into();
        r.system.sched_rt_runtime_us = Some(-1);
        let g = r.gate();
        assert_eq!(g.failures.len(), 2, "{g}");
        assert!(g.failures[0].contains("cpus [0, 1]"));
        assert!(g.failures[1].starts_with("stack pre-fault failed"));
        let w = g.warnings.join("\n");
        for expected in [
            "RT throttling is off",
            "heap trimming",
            "cpu 1 is not isolated",
            "cpu1 powersave",
        ] {
            assert!(w.contains(expected), "{expected}: {w}");
        }
    }

    #[test]
    fn display_is_a_readable_multi_line_report() {
        let mut r = good();
        r.thread.scheduling = eperm();
        let text = r.to_string();
        for expected in [
            "real-time start-up report",
            "PREEMPT_RT: yes",
            "scheduling        SCHED_FIFO priority 80 (requested SCHED_FIFO priority 80): FAILED",
            "VmLck 4096 kB",
            "cpu idle latency  PM QoS request 0 us: ok; system-wide limit 0 us",
            "stack pre-fault   512 KiB: ok",
            "cpu affinity      cpu 1: ok; runs on cpus [1]",
            "RLIMIT_RTPRIO     95 (hard 95)",
            "RLIMIT_MEMLOCK    unlimited (hard unlimited)",
            "cpufreq governor  cpu1 performance",
            "cpu cgroup        v2 /system.slice/ehsd.service: cpu.rt_runtime_us absent",
            "isolcpus=nohz,domain,1 nohz_full=-",
            "gate              FAIL (1 failures, 0 warnings)\n    failure: SCHED_FIFO not set",
        ] {
            assert!(text.contains(expected), "missing {expected:?} in\n{text}");
        }
        assert!(text.lines().count() >= 14);
    }

    #[test]
    fn report_and_gate_serialise_to_json() {
        let r = good();
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["thread"]["scheduling"]["status"], "done");
        assert_eq!(json["thread"]["effective"]["policy"], "fifo");
        assert_eq!(
            json["system"]["rlimit_memlock_bytes"]["soft"],
            serde_json::Value::Null
        );
        let g = serde_json::to_value(r.gate()).unwrap();
        assert_eq!(g["failures"].as_array().map(Vec::len), Some(0));
    }
}
