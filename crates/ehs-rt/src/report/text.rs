//! How the start-up report, its gate and the thread's scheduling read as text.

use std::fmt;

use super::{Gate, StartupReport};
use crate::apply::{Policy, Scheduling, Step};
use crate::probe::Rlimit;

/// A limit, or `unlimited`.
pub(super) fn fmt_limit(value: Option<u64>, unit: &str) -> String {
    value.map_or("unlimited".to_owned(), |v| format!("{v}{unit}"))
}

fn fmt_rlimit(limit: Option<Rlimit>, unit: &str) -> String {
    limit.map_or("unreadable".to_owned(), |l| {
        format!(
            "{} (hard {})",
            fmt_limit(l.soft, unit),
            fmt_limit(l.hard, unit)
        )
    })
}

fn fmt_opt(value: Option<&str>) -> &str {
    value.unwrap_or("-")
}

impl fmt::Display for Scheduling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self.policy {
            Policy::Other => "SCHED_OTHER".to_owned(),
            Policy::Fifo => "SCHED_FIFO".to_owned(),
            Policy::RoundRobin => "SCHED_RR".to_owned(),
            Policy::Batch => "SCHED_BATCH".to_owned(),
            Policy::Idle => "SCHED_IDLE".to_owned(),
            Policy::Deadline => "SCHED_DEADLINE".to_owned(),
            Policy::Unknown(n) => format!("policy {n}"),
        };
        write!(f, "{name} priority {}", self.priority)
    }
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Step::Done => f.write_str("ok"),
            Step::NotRequested => f.write_str("not requested"),
            Step::Failed { error, .. } => write!(f, "FAILED: {error}"),
        }
    }
}

impl fmt::Display for Gate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = if self.passed() { "PASS" } else { "FAIL" };
        write!(
            f,
            "{verdict} ({} failures, {} warnings)",
            self.failures.len(),
            self.warnings.len()
        )?;
        for failure in &self.failures {
            write!(f, "\n    failure: {failure}")?;
        }
        for warning in &self.warnings {
            write!(f, "\n    warning: {warning}")?;
        }
        Ok(())
    }
}

impl fmt::Display for StartupReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, t) = (&self.system, &self.thread);
        writeln!(f, "real-time start-up report")?;
        writeln!(
            f,
            "  kernel            {} {} (PREEMPT_RT: {})",
            s.kernel_release,
            s.kernel_version,
            if s.preempt_rt { "yes" } else { "no" }
        )?;
        writeln!(
            f,
            "  scheduling        {} (requested SCHED_FIFO priority {}): {}",
            t.effective
                .map_or("unreadable".to_owned(), |e| e.to_string()),
            t.requested_priority,
            t.scheduling
        )?;
        writeln!(
            f,
            "  memory locking    mlockall(MCL_CURRENT|MCL_FUTURE): {}; VmLck {}",
            t.lock_memory,
            s.locked_memory_kib
                .map_or("unreadable".to_owned(), |k| format!("{k} kB"))
        )?;
        writeln!(
            f,
            "  cpu idle latency  PM QoS request {}: {}; system-wide limit {}",
            t.requested_cpu_latency_limit_us
                .map_or("-".to_owned(), |us| format!("{us} us")),
            t.cpu_latency,
            s.cpu_latency_limit_us
                .map_or("unreadable".to_owned(), |us| format!("{us} us"))
        )?;
        writeln!(f, "  heap tuning       {}", t.malloc_tuning)?;
        writeln!(
            f,
            "  stack pre-fault   {} KiB: {}",
            t.requested_prefault_stack_bytes >> 10,
            t.prefault_stack
        )?;
        writeln!(
            f,
            "  cpu affinity      {}: {}; runs on cpus {:?}",
            t.requested_cpu
                .map_or("any cpu".to_owned(), |c| format!("cpu {c}")),
            t.affinity,
            t.effective_cpus
        )?;
        writeln!(f, "  RLIMIT_RTPRIO     {}", fmt_rlimit(s.rlimit_rtprio, ""))?;
        writeln!(
            f,
            "  RLIMIT_MEMLOCK    {}",
            fmt_rlimit(s.rlimit_memlock_bytes, " bytes")
        )?;
        let governors = if s.governors.is_empty() {
            "unavailable".to_owned()
        } else {
            s.governors
                .iter()
                .map(|g| format!("cpu{} {}", g.cpu, g.governor))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(f, "  cpufreq governor  {governors}")?;
        let fmt_i64 = |v: Option<i64>| v.map_or("-".to_owned(), |v| v.to_string());
        writeln!(
            f,
            "  RT throttling     sched_rt_runtime_us {} per sched_rt_period_us {}",
            fmt_i64(s.sched_rt_runtime_us),
            fmt_i64(s.sched_rt_period_us)
        )?;
        match &s.cpu_cgroup {
            Some(cg) => writeln!(
                f,
                "  cpu cgroup        v{} {}: cpu.rt_runtime_us {}",
                cg.version,
                cg.path,
                cg.rt_runtime_us
                    .map_or("absent".to_owned(), |v| v.to_string())
            )?,
            None => writeln!(f, "  cpu cgroup        unreadable")?,
        }
        let c = &s.cmdline;
        writeln!(
            f,
            "  boot parameters   isolcpus={} nohz_full={} rcu_nocbs={} irqaffinity={} \
             rt_group_sched={}",
            fmt_opt(c.isolcpus.as_deref()),
            fmt_opt(c.nohz_full.as_deref()),
            fmt_opt(c.rcu_nocbs.as_deref()),
            fmt_opt(c.irqaffinity.as_deref()),
            fmt_opt(c.rt_group_sched.as_deref())
        )?;
        write!(f, "  gate              {}", self.gate())
    }
}
