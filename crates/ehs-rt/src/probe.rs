//! What the machine offers a real-time thread: kernel, limits, CPU frequency
//! governors, RT throttling and RT group scheduling, boot-time CPU isolation.
//!
//! Reading is done at start-up (it allocates); the parsers are pure functions.

use std::fs;
use std::path::Path;

use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit};
use serde::Serialize;

/// Facts about the machine and this process, read once at start-up.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SystemInfo {
    /// `uname -r`.
    pub kernel_release: String,
    /// `uname -v`.
    pub kernel_version: String,
    /// Whether the kernel is PREEMPT_RT.
    pub preempt_rt: bool,
    /// RLIMIT_RTPRIO of this process; `None` if unreadable.
    pub rlimit_rtprio: Option<Rlimit>,
    /// RLIMIT_MEMLOCK of this process, bytes; `None` if unreadable.
    pub rlimit_memlock_bytes: Option<Rlimit>,
    /// Locked memory of this process (`VmLck`), KiB; `None` if unreadable.
    pub locked_memory_kib: Option<u64>,
    /// The system-wide PM QoS CPU latency limit (`/dev/cpu_dma_latency`), µs;
    /// 2000000000 means no limit; `None` if unreadable (it needs root).
    pub cpu_latency_limit_us: Option<i64>,
    /// The cpufreq governor of every CPU that has one; empty: unavailable (e.g. a VM).
    pub governors: Vec<CpuGovernor>,
    /// `/proc/sys/kernel/sched_rt_runtime_us` (-1: RT throttling off).
    pub sched_rt_runtime_us: Option<i64>,
    /// `/proc/sys/kernel/sched_rt_period_us`.
    pub sched_rt_period_us: Option<i64>,
    /// The calling thread's cpu cgroup and its RT budget.
    pub cpu_cgroup: Option<CpuCgroup>,
    /// CPU isolation and scheduling settings from `/proc/cmdline`.
    pub cmdline: KernelCmdline,
}

/// A resource limit; `None` is unlimited.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Rlimit {
    /// Soft limit.
    pub soft: Option<u64>,
    /// Hard limit.
    pub hard: Option<u64>,
}

/// One CPU's cpufreq governor.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct CpuGovernor {
    /// CPU number.
    pub cpu: usize,
    /// `scaling_governor`, e.g. `performance`.
    pub governor: String,
}

/// The cpu cgroup of the calling thread.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct CpuCgroup {
    /// cgroup v1 (a separate `cpu` hierarchy) or v2 (unified).
    pub version: u8,
    /// Path inside the hierarchy, e.g. `/system.slice/ehsd.service`.
    pub path: String,
    /// Its `cpu.rt_runtime_us`: present only with RT group scheduling on cgroup v1.
    /// 0 means no SCHED_FIFO/RR thread may run in this group.
    pub rt_runtime_us: Option<i64>,
}

/// Boot parameters that matter to a real-time thread.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct KernelCmdline {
    /// `isolcpus=` value.
    pub isolcpus: Option<String>,
    /// `nohz_full=` value.
    pub nohz_full: Option<String>,
    /// `rcu_nocbs=` value.
    pub rcu_nocbs: Option<String>,
    /// `irqaffinity=` value.
    pub irqaffinity: Option<String>,
    /// `rt_group_sched=` value (kernel 6.16+: 0 disables RT group scheduling).
    pub rt_group_sched: Option<String>,
}

impl SystemInfo {
    /// Reads everything; a fact that cannot be read is left empty, never an error.
    pub fn probe() -> Self {
        let kernel_release = read_trimmed("/proc/sys/kernel/osrelease").unwrap_or_default();
        let kernel_version = read_trimmed("/proc/sys/kernel/version").unwrap_or_default();
        let realtime_flag = read_trimmed("/sys/kernel/realtime");
        Self {
            preempt_rt: is_preempt_rt(&kernel_version, realtime_flag.as_deref()),
            kernel_release,
            kernel_version,
            rlimit_rtprio: rlimit(Resource::RLIMIT_RTPRIO),
            rlimit_memlock_bytes: rlimit(Resource::RLIMIT_MEMLOCK),
            locked_memory_kib: fs::read_to_string("/proc/self/status")
                .ok()
                .and_then(|s| vm_locked_kib(&s)),
            cpu_latency_limit_us: cpu_latency_limit_us(),
            governors: governors(Path::new("/sys/devices/system/cpu")),
            sched_rt_runtime_us: read_i64("/proc/sys/kernel/sched_rt_runtime_us"),
            sched_rt_period_us: read_i64("/proc/sys/kernel/sched_rt_period_us"),
            cpu_cgroup: cpu_cgroup(),
            cmdline: fs::read_to_string("/proc/cmdline")
                .map(|s| KernelCmdline::parse(&s))
                .unwrap_or_default(),
        }
    }
}

impl KernelCmdline {
    /// Parses a kernel command line; arguments after `--` belong to init and are ignored.
    pub fn parse(cmdline: &str) -> Self {
        let mut out = Self::default();
        for arg in cmdline.split_whitespace() {
            if arg == "--" {
                break;
            }
            let Some((key, value)) = arg.split_once('=') else {
                continue;
            };
            let value = Some(value.trim_matches('"').to_owned());
            match key {
                "isolcpus" => out.isolcpus = value,
                "nohz_full" => out.nohz_full = value,
                "rcu_nocbs" => out.rcu_nocbs = value,
                "irqaffinity" => out.irqaffinity = value,
                "rt_group_sched" => out.rt_group_sched = value,
                _ => {}
            }
        }
        out
    }
}

/// Whether `uname -v` or `/sys/kernel/realtime` marks a PREEMPT_RT kernel.
/// Mainline RT kernels print `PREEMPT_RT` in the version; older RT patches `PREEMPT RT`.
pub(crate) fn is_preempt_rt(version: &str, realtime_flag: Option<&str>) -> bool {
    if realtime_flag.map(str::trim) == Some("1") {
        return true;
    }
    let words: Vec<&str> = version.split_whitespace().collect();
    words.contains(&"PREEMPT_RT") || words.windows(2).any(|w| w[0] == "PREEMPT" && w[1] == "RT")
}

/// Whether CPU list `list` (e.g. `1-3,5` or `nohz,domain,2-3`) contains `cpu`.
/// Flags and malformed items are ignored.
pub(crate) fn cpu_list_contains(list: &str, cpu: usize) -> bool {
    list.split(',').any(|item| {
        // A range may carry a group stride: `0-7:2/4`.
        let range = item.split(':').next().unwrap_or(item);
        match range.split_once('-') {
            Some((lo, hi)) => match (lo.parse::<usize>(), hi.parse::<usize>()) {
                (Ok(lo), Ok(hi)) => (lo..=hi).contains(&cpu),
                _ => false,
            },
            None => range.parse::<usize>() == Ok(cpu),
        }
    })
}

/// `VmLck` from `/proc/self/status`, KiB.
pub(crate) fn vm_locked_kib(status: &str) -> Option<u64> {
    status.lines().find_map(|line| {
        let rest = line.strip_prefix("VmLck:")?;
        rest.split_whitespace().next()?.parse().ok()
    })
}

/// The cpu cgroup path from `/proc/thread-self/cgroup`: the v1 line whose controller
/// list names `cpu`, else the v2 (`0::`) line. Returns (version, path).
pub(crate) fn cgroup_cpu_path(cgroup: &str) -> Option<(u8, String)> {
    let mut unified = None;
    for line in cgroup.lines() {
        let mut fields = line.splitn(3, ':');
        let (Some(id), Some(controllers), Some(path)) =
            (fields.next(), fields.next(), fields.next())
        else {
            continue;
        };
        if controllers.split(',').any(|c| c == "cpu") {
            return Some((1, path.to_owned()));
        }
        if id == "0" && controllers.is_empty() {
            unified = Some((2, path.to_owned()));
        }
    }
    unified
}

/// Mount point of the cgroup v1 hierarchy that carries the `cpu` controller, from
/// `/proc/self/mountinfo`.
pub(crate) fn cpu_cgroup_v1_mount(mountinfo: &str) -> Option<String> {
    mountinfo.lines().find_map(|line| {
        let (mount, fs) = line.split_once(" - ")?;
        let mut fs = fs.split_whitespace();
        let (fstype, _source, options) = (fs.next()?, fs.next()?, fs.next()?);
        if fstype != "cgroup" || !options.split(',').any(|o| o == "cpu") {
            return None;
        }
        mount.split_whitespace().nth(4).map(str::to_owned)
    })
}

fn cpu_cgroup() -> Option<CpuCgroup> {
    let cgroup = fs::read_to_string("/proc/thread-self/cgroup")
        .or_else(|_| fs::read_to_string("/proc/self/cgroup"))
        .ok()?;
    let (version, path) = cgroup_cpu_path(&cgroup)?;
    let rt_runtime_us = if version == 1 {
        let mountinfo = fs::read_to_string("/proc/self/mountinfo").ok()?;
        let mount = cpu_cgroup_v1_mount(&mountinfo)?;
        read_i64(&format!(
            "{mount}/{}/cpu.rt_runtime_us",
            path.trim_start_matches('/')
        ))
    } else {
        read_i64(&format!(
            "/sys/fs/cgroup/{}/cpu.rt_runtime_us",
            path.trim_start_matches('/')
        ))
    };
    Some(CpuCgroup {
        version,
        path,
        rt_runtime_us,
    })
}

fn cpu_latency_limit_us() -> Option<i64> {
    let mut value = [0u8; 4];
    let mut file = fs::File::open("/dev/cpu_dma_latency").ok()?;
    std::io::Read::read_exact(&mut file, &mut value).ok()?;
    Some(i64::from(i32::from_ne_bytes(value)))
}

fn governors(cpu_dir: &Path) -> Vec<CpuGovernor> {
    let Ok(entries) = fs::read_dir(cpu_dir) else {
        return Vec::new();
    };
    let mut out: Vec<CpuGovernor> = entries
        .filter_map(|e| {
            let e = e.ok()?;
            let cpu = e.file_name().to_str()?.strip_prefix("cpu")?.parse().ok()?;
            let governor = read_trimmed(e.path().join("cpufreq/scaling_governor"))?;
            Some(CpuGovernor { cpu, governor })
        })
        .collect();
    out.sort_by_key(|g| g.cpu);
    out
}

fn rlimit(resource: Resource) -> Option<Rlimit> {
    let finite = |v| (v != RLIM_INFINITY).then_some(v);
    let (soft, hard) = getrlimit(resource).ok()?;
    Some(Rlimit {
        soft: finite(soft),
        hard: finite(hard),
    })
}

fn read_trimmed(path: impl AsRef<Path>) -> Option<String> {
    fs::read_to_string(path).ok().map(|s| s.trim().to_owned())
}

fn read_i64(path: &str) -> Option<i64> {
    read_trimmed(path)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preempt_rt_is_recognised_from_version_or_sysfs() {
        // This VM (Firecracker guest kernel 6.18): not RT.
        assert!(!is_preempt_rt("#1 SMP PREEMPT_DYNAMIC @0", None));
        // Debian 12 stock and RT kernels.
        assert!(!is_preempt_rt(
            "#1 SMP PREEMPT_DYNAMIC Debian 6.1.129-1 (2025-03-06)",
            None
        ));
        assert!(is_preempt_rt(
            "#1 SMP PREEMPT_RT Debian 6.1.129-1 (2025-03-06)",
            None
        ));
        // Older out-of-tree RT patch wording.
        assert!(is_preempt_rt(
            "#1 SMP PREEMPT RT Debian 4.19.67-2+deb10u2 (2019-11-11)",
            None
        ));
        // /sys/kernel/realtime is authoritative when present.
        assert!(is_preempt_rt("#1 SMP", Some("1\n")));
        assert!(!is_preempt_rt("#1 SMP PREEMPT", Some("0")));
        // A word that merely contains the text does not count.
        assert!(!is_preempt_rt("#1 SMP PREEMPT_RTX", None));
    }

    #[test]
    fn cmdline_parameters_before_the_init_separator() {
        let c = KernelCmdline::parse(
            "BOOT_IMAGE=/vmlinuz root=/dev/sda1 ro quiet isolcpus=nohz,domain,2-3 \
             nohz_full=2-3 rcu_nocbs=2-3 irqaffinity=0-1 rt_group_sched=0 -- nohz_full=9\n",
        );
        assert_eq!(c.isolcpus.as_deref(), Some("nohz,domain,2-3"));
        assert_eq!(c.nohz_full.as_deref(), Some("2-3"));
        assert_eq!(c.rcu_nocbs.as_deref(), Some("2-3"));
        assert_eq!(c.irqaffinity.as_deref(), Some("0-1"));
        assert_eq!(c.rt_group_sched.as_deref(), Some("0"));
        // This machine's command line: nothing set, init's arguments ignored.
        let vm = KernelCmdline::parse(
            "mitigations=auto console=ttyS0 quiet panic=1 nomodule rdinit=/process_api \
             -- --firecracker-init --addr 0.0.0.0:2024",
        );
        assert_eq!(vm, KernelCmdline::default());
    }

    #[test]
    fn cpu_lists() {
        assert!(cpu_list_contains("2-3", 3));
        assert!(!cpu_list_contains("2-3", 1));
        assert!(cpu_list_contains("nohz,domain,managed_irq,1,4-5", 1));
        assert!(cpu_list_contains("nohz,domain,managed_irq,1,4-5", 5));
        assert!(!cpu_list_contains("nohz,domain", 0));
        assert!(cpu_list_contains("0-7:2/4", 6));
        assert!(!cpu_list_contains("", 0));
        assert!(!cpu_list_contains("a-b,x", 0));
    }

    #[test]
    fn locked_memory_from_proc_status() {
        let status = "Name:\tehsd\nVmPeak:\t  12345 kB\nVmLck:\t    4128 kB\nVmPin:\t 0 kB\n";
        assert_eq!(vm_locked_kib(status), Some(4128));
        assert_eq!(vm_locked_kib("Name:\tx\n"), None);
    }

    #[test]
    fn cgroup_v1_hybrid_and_v2_paths() {
        // This machine: v1 hierarchies beside an empty unified one.
        let hybrid = "9:name=systemd:/\n4:memory:/process_api/818\n2:cpuacct:/\n1:cpu:/\n0::/\n";
        assert_eq!(cgroup_cpu_path(hybrid), Some((1, "/".to_owned())));
        // A systemd service on a v1 system with co-mounted cpu,cpuacct.
        let service =
            "5:cpu,cpuacct:/system.slice/ehsd.service\n1:name=systemd:/system.slice/ehsd.service\n";
        assert_eq!(
            cgroup_cpu_path(service),
            Some((1, "/system.slice/ehsd.service".to_owned()))
        );
        // Pure v2.
        assert_eq!(
            cgroup_cpu_path("0::/system.slice/ehsd.service\n"),
            Some((2, "/system.slice/ehsd.service".to_owned()))
        );
        assert_eq!(cgroup_cpu_path(""), None);
    }

    #[test]
    fn cpu_hierarchy_mount_point() {
        let mountinfo = "\
25 1 0:23 / /sys/fs/cgroup rw,relatime - tmpfs tmpfs rw,mode=755
26 25 0:24 / /sys/fs/cgroup/cpuacct rw,relatime - cgroup cgroup rw,cpuacct
27 25 0:25 / /sys/fs/cgroup/cpu rw,relatime - cgroup cgroup rw,cpu
30 25 0:28 / /sys/fs/cgroup/unified rw,relatime - cgroup2 cgroup2 rw
";
        assert_eq!(
            cpu_cgroup_v1_mount(mountinfo).as_deref(),
            Some("/sys/fs/cgroup/cpu")
        );
        let comounted =
            "31 25 0:29 / /sys/fs/cgroup/cpu,cpuacct rw shared:9 - cgroup cgroup rw,cpu,cpuacct\n";
        assert_eq!(
            cpu_cgroup_v1_mount(comounted).as_deref(),
            Some("/sys/fs/cgroup/cpu,cpuacct")
        );
        assert_eq!(
            cpu_cgroup_v1_mount("30 25 0:28 / /sys/fs/cgroup rw - cgroup2 cgroup2 rw\n"),
            None
        );
    }

    #[test]
    fn governors_from_a_sysfs_tree() {
        let dir = std::env::temp_dir().join(format!("ehs-rt-governors-{}", std::process::id()));
        for (cpu, gov) in [(1, Some("powersave")), (0, Some("performance")), (2, None)] {
            let cpufreq = dir.join(format!("cpu{cpu}/cpufreq"));
            fs::create_dir_all(&cpufreq).unwrap();
            if let Some(gov) = gov {
                fs::write(cpufreq.join("scaling_governor"), format!("{gov}\n")).unwrap();
            }
        }
        fs::create_dir_all(dir.join("cpuidle")).unwrap();
        let g = governors(&dir);
        fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            g,
            vec![
                CpuGovernor {
                    cpu: 0,
                    governor: "performance".into()
                },
                CpuGovernor {
                    cpu: 1,
                    governor: "powersave".into()
                },
            ]
        );
        assert!(governors(Path::new("/nonexistent")).is_empty());
    }

    #[test]
    fn probe_reads_this_machine() {
        let s = SystemInfo::probe();
        assert!(!s.kernel_release.is_empty());
        assert!(s.sched_rt_period_us.is_some());
        assert!(s.cpu_cgroup.is_some());
    }
}
