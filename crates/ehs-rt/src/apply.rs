//! Start-up of the real-time thread: heap tuning, memory locking, CPU affinity, stack
//! pre-faulting and SCHED_FIFO, each step reporting success or its errno.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::mem::MaybeUninit;
use std::sync::OnceLock;

use nix::errno::Errno;
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::unistd::Pid;
use serde::Serialize;

use crate::config::RtConfig;

/// The outcome of one start-up step.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Step {
    /// The step succeeded.
    Done,
    /// The configuration did not ask for this step.
    NotRequested,
    /// The step failed.
    Failed {
        /// The errno, where the call reports one.
        errno: Option<i32>,
        /// What failed, in one line.
        error: String,
    },
}

impl Step {
    fn from_errno(call: &str, errno: Errno) -> Self {
        Step::Failed {
            errno: Some(errno as i32),
            error: format!("{call}: {errno}"),
        }
    }

    fn from_io(call: &str, error: io::Error) -> Self {
        Step::Failed {
            errno: error.raw_os_error(),
            error: format!("{call}: {error}"),
        }
    }

    fn failed(error: String) -> Self {
        Step::Failed { errno: None, error }
    }
}

/// A scheduling policy as the kernel reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// SCHED_OTHER, the default time-sharing policy.
    Other,
    /// SCHED_FIFO.
    Fifo,
    /// SCHED_RR.
    RoundRobin,
    /// SCHED_BATCH.
    Batch,
    /// SCHED_IDLE.
    Idle,
    /// SCHED_DEADLINE.
    Deadline,
    /// A policy number this crate does not know.
    Unknown(i32),
}

impl Policy {
    fn from_raw(policy: i32) -> Self {
        match policy & !libc::SCHED_RESET_ON_FORK {
            libc::SCHED_OTHER => Policy::Other,
            libc::SCHED_FIFO => Policy::Fifo,
            libc::SCHED_RR => Policy::RoundRobin,
            libc::SCHED_BATCH => Policy::Batch,
            libc::SCHED_IDLE => Policy::Idle,
            libc::SCHED_DEADLINE => Policy::Deadline,
            other => Policy::Unknown(other),
        }
    }
}

/// A thread's scheduling policy and static priority.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Scheduling {
    /// The policy.
    pub policy: Policy,
    /// The static priority (0 for non-real-time policies).
    pub priority: i32,
}

/// What [`apply_current_thread`] did, step by step, and the state it left.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct RtReport {
    /// The SCHED_FIFO priority asked for.
    pub requested_priority: i32,
    /// The CPU asked for, if any.
    pub requested_cpu: Option<usize>,
    /// The stack pre-fault asked for, bytes.
    pub requested_prefault_stack_bytes: usize,
    /// `mallopt(M_TRIM_THRESHOLD, -1)` and `mallopt(M_MMAP_MAX, 0)`: freed heap memory
    /// stays mapped (and locked) instead of going back to the kernel.
    pub malloc_tuning: Step,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: Step,
    /// The PM QoS CPU latency limit asked for, µs, if any.
    pub requested_cpu_latency_limit_us: Option<u32>,
    /// The PM QoS CPU latency request through `/dev/cpu_dma_latency`, held until the
    /// process exits.
    pub cpu_latency: Step,
    /// `sched_setaffinity` of this thread to the configured CPU.
    pub affinity: Step,
    /// Touching the stack so that its pages are resident before the loop starts.
    pub prefault_stack: Step,
    /// `pthread_setschedparam(SCHED_FIFO | SCHED_RESET_ON_FORK, priority)`.
    pub scheduling: Step,
    /// This thread's policy as the kernel reports it afterwards (`sched_getscheduler`);
    /// `None` if it could not be read.
    pub effective: Option<Scheduling>,
    /// The CPUs this thread may run on afterwards; empty if they could not be read.
    pub effective_cpus: Vec<usize>,
}

/// The PM QoS CPU latency device: a request lasts while the file stays open.
const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";
/// This process's PM QoS CPU latency request; never closed, so held until exit.
static CPU_LATENCY_REQUEST: OnceLock<File> = OnceLock::new();

/// Bytes of stack that must remain below the pre-faulted region.
const PREFAULT_MARGIN_BYTES: usize = 64 << 10;
/// Stack bytes touched per recursion level.
const PREFAULT_CHUNK_BYTES: usize = 16 << 10;
/// The smallest page size of any supported platform.
const MIN_PAGE_BYTES: usize = 4 << 10;

/// Prepares the calling thread for real-time work, in this order: heap tuning,
/// `mlockall` and the PM QoS CPU latency request (all three process-wide), CPU
/// affinity, stack pre-fault, SCHED_FIFO.
///
/// Never panics: every step's success or error is in the report, to be judged by
/// [`crate::StartupReport::gate`]. Call it once, on the thread that will run the loop,
/// before the loop; it allocates. Threads and processes this thread creates afterwards
/// start as SCHED_OTHER (`SCHED_RESET_ON_FORK`).
pub fn apply_current_thread(cfg: &RtConfig) -> RtReport {
    let malloc_tuning = tune_malloc();
    let lock_memory = if cfg.lock_memory {
        match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            Ok(()) => Step::Done,
            Err(e) => Step::from_errno("mlockall", e),
        }
    } else {
        Step::NotRequested
    };
    let requested_cpu_latency_limit_us = cfg.limit_cpu_latency.then_some(cfg.cpu_latency_limit_us);
    let cpu_latency = match requested_cpu_latency_limit_us {
        Some(limit_us) => limit_cpu_latency(limit_us),
        None => Step::NotRequested,
    };
    let affinity = match cfg.cpu {
        Some(cpu) => pin_to(cpu),
        None => Step::NotRequested,
    };
    let prefault_stack = prefault_stack(cfg.prefault_stack_bytes);
    let scheduling = set_fifo(cfg.priority);
    RtReport {
        requested_priority: cfg.priority,
        requested_cpu: cfg.cpu,
        requested_prefault_stack_bytes: cfg.prefault_stack_bytes,
        malloc_tuning,
        lock_memory,
        requested_cpu_latency_limit_us,
        cpu_latency,
        affinity,
        prefault_stack,
        scheduling,
        effective: current_scheduling(),
        effective_cpus: current_cpus(),
    }
}

#[cfg(target_env = "gnu")]
fn tune_malloc() -> Step {
    // SAFETY: mallopt only changes glibc's allocator parameters; both values are valid.
    let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, -1) };
    // SAFETY: as above.
    let mmap = unsafe { libc::mallopt(libc::M_MMAP_MAX, 0) };
    if trim == 1 && mmap == 1 {
        Step::Done
    } else {
        Step::failed(format!(
            "mallopt refused: M_TRIM_THRESHOLD -> {trim}, M_MMAP_MAX -> {mmap}"
        ))
    }
}

#[cfg(not(target_env = "gnu"))]
fn tune_malloc() -> Step {
    Step::failed("mallopt is only available with glibc".to_owned())
}

/// Opens (once per process) and sets the PM QoS CPU latency request.
fn limit_cpu_latency(limit_us: u32) -> Step {
    let file = match CPU_LATENCY_REQUEST.get() {
        Some(file) => file,
        None => match OpenOptions::new().write(true).open(CPU_DMA_LATENCY) {
            // If another thread won the race, its request is kept and this one closed.
            Ok(file) => CPU_LATENCY_REQUEST.get_or_init(|| file),
            Err(e) => return Step::from_io(&format!("open {CPU_DMA_LATENCY}"), e),
        },
    };
    // A 4-byte write is the limit as a binary s32; writing again updates the request.
    let value = i32::try_from(limit_us).unwrap_or(i32::MAX);
    match (&*file).write_all(&value.to_ne_bytes()) {
        Ok(()) => Step::Done,
        Err(e) => Step::from_io(&format!("write {CPU_DMA_LATENCY}"), e),
    }
}

fn pin_to(cpu: usize) -> Step {
    let mut set = CpuSet::new();
    if let Err(e) = set.set(cpu) {
        return Step::from_errno("CpuSet::set", e);
    }
    // Pid 0: the calling thread.
    match sched_setaffinity(Pid::from_raw(0), &set) {
        Ok(()) => Step::Done,
        Err(e) => Step::from_errno("sched_setaffinity", e),
    }
}

fn set_fifo(priority: i32) -> Step {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self() is the live calling thread; `param` is a valid sched_param.
    let rc = unsafe {
        libc::pthread_setschedparam(
            libc::pthread_self(),
            libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK,
            &param,
        )
    };
    if rc == 0 {
        Step::Done
    } else {
        Step::from_errno("pthread_setschedparam(SCHED_FIFO)", Errno::from_raw(rc))
    }
}

/// The kernel's view of the calling thread. `pthread_getschedparam` would return
/// glibc's cached copy of what was last set, which proves nothing.
fn current_scheduling() -> Option<Scheduling> {
    // SAFETY: pid 0 is the calling thread; no pointers involved.
    let policy = unsafe { libc::sched_getscheduler(0) };
    if policy < 0 {
        return None;
    }
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid, writable sched_param.
    if unsafe { libc::sched_getparam(0, &mut param) } != 0 {
        return None;
    }
    Some(Scheduling {
        policy: Policy::from_raw(policy),
        priority: param.sched_priority,
    })
}

fn current_cpus() -> Vec<usize> {
    match sched_getaffinity(Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count())
            .filter(|&cpu| set.is_set(cpu).unwrap_or(false))
            .collect(),
        Err(_) => Vec::new(),
    }
}

fn prefault_stack(bytes: usize) -> Step {
    if bytes == 0 {
        return Step::NotRequested;
    }
    let Some(headroom) = stack_headroom() else {
        return Step::failed("cannot read this thread's stack bounds".to_owned());
    };
    let needed = bytes + PREFAULT_MARGIN_BYTES;
    if headroom < needed {
        return Step::failed(format!(
            "only {headroom} bytes of stack below the caller, {needed} needed: \
             give the thread a larger stack"
        ));
    }
    touch_stack(bytes);
    Step::Done
}

/// Bytes between the current stack position and the lowest usable stack address.
fn stack_headroom() -> Option<usize> {
    let mut attr = MaybeUninit::<libc::pthread_attr_t>::uninit();
    // SAFETY: `attr` is writable; on success it is initialised and destroyed below.
    if unsafe { libc::pthread_getattr_np(libc::pthread_self(), attr.as_mut_ptr()) } != 0 {
        return None;
    }
    let mut low: *mut libc::c_void = std::ptr::null_mut();
    let mut size: libc::size_t = 0;
    // SAFETY: `attr` was initialised by pthread_getattr_np; the outputs are writable.
    let rc = unsafe { libc::pthread_attr_getstack(attr.as_ptr(), &mut low, &mut size) };
    // SAFETY: initialised above and not used afterwards.
    unsafe { libc::pthread_attr_destroy(attr.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    let here = std::hint::black_box(0u8);
    let here_addr = std::ptr::addr_of!(here) as usize;
    here_addr.checked_sub(low as usize)
}

/// Writes one byte per page of `bytes` of fresh stack, a chunk per recursion level, so
/// that the pages are faulted in (and, after `mlockall`, locked) before the loop.
#[inline(never)]
fn touch_stack(bytes: usize) {
    let mut chunk = [0u8; PREFAULT_CHUNK_BYTES];
    for offset in (0..PREFAULT_CHUNK_BYTES).step_by(MIN_PAGE_BYTES) {
        // SAFETY: `offset` is inside `chunk`; a volatile write keeps the store.
        unsafe { std::ptr::write_volatile(chunk.as_mut_ptr().add(offset), 1) };
    }
    if bytes > PREFAULT_CHUNK_BYTES {
        touch_stack(bytes - PREFAULT_CHUNK_BYTES);
    }
    // Keeps `chunk` live across the recursive call, so each level has its own frame.
    std::hint::black_box(&chunk);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policies_decode_and_ignore_the_reset_on_fork_flag() {
        assert_eq!(Policy::from_raw(libc::SCHED_OTHER), Policy::Other);
        assert_eq!(
            Policy::from_raw(libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK),
            Policy::Fifo
        );
        assert_eq!(Policy::from_raw(libc::SCHED_RR), Policy::RoundRobin);
        assert_eq!(Policy::from_raw(libc::SCHED_DEADLINE), Policy::Deadline);
        assert_eq!(Policy::from_raw(42), Policy::Unknown(42));
    }

    #[test]
    fn steps_serialise_with_a_status_tag() {
        let failed = Step::from_errno("mlockall", Errno::ENOMEM);
        let json = serde_json::to_string(&failed).unwrap();
        assert_eq!(
            json,
            r#"{"status":"failed","errno":12,"error":"mlockall: ENOMEM: Out of memory"}"#
        );
        assert_eq!(
            serde_json::to_string(&Step::Done).unwrap(),
            r#"{"status":"done"}"#
        );
    }

    #[test]
    fn prefault_refuses_more_than_the_stack_holds() {
        let result = std::thread::Builder::new()
            .stack_size(256 << 10)
            .spawn(|| (prefault_stack(128 << 10), prefault_stack(4 << 20)))
            .unwrap()
            .join()
            .unwrap();
        assert_eq!(result.0, Step::Done);
        assert!(
            matches!(&result.1, Step::Failed { errno: None, error } if error.contains("larger stack")),
            "{:?}",
            result.1
        );
        assert_eq!(prefault_stack(0), Step::NotRequested);
    }

    #[test]
    fn applying_to_a_test_thread_reports_every_step() {
        // Runs on its own thread so that SCHED_FIFO does not leak into other tests.
        let cfg = RtConfig {
            priority: 10,
            cpu: Some(0),
            lock_memory: false,
            limit_cpu_latency: false,
            prefault_stack_bytes: 64 << 10,
            ..RtConfig::default()
        };
        let r = std::thread::spawn(move || apply_current_thread(&cfg))
            .join()
            .unwrap();
        assert_eq!(r.lock_memory, Step::NotRequested);
        assert_eq!(r.cpu_latency, Step::NotRequested);
        assert_eq!(r.requested_cpu_latency_limit_us, None);
        assert_eq!(r.prefault_stack, Step::Done);
        assert_eq!(r.affinity, Step::Done);
        assert_eq!(r.effective_cpus, vec![0]);
        assert_eq!(r.requested_priority, 10);
        // SCHED_FIFO needs CAP_SYS_NICE or RLIMIT_RTPRIO: check consistency either way.
        match r.scheduling {
            Step::Done => assert_eq!(
                r.effective,
                Some(Scheduling {
                    policy: Policy::Fifo,
                    priority: 10
                })
            ),
            _ => assert_eq!(r.effective.map(|s| s.policy), Some(Policy::Other)),
        }
    }

    #[test]
    fn the_cpu_latency_request_is_held_and_visible_system_wide() {
        // Needs write access to /dev/cpu_dma_latency (root); check consistency either way.
        match limit_cpu_latency(7) {
            Step::Done => {
                let limit = crate::probe::SystemInfo::probe().cpu_latency_limit_us;
                assert!(limit.is_some_and(|l| l <= 7), "{limit:?}");
                // A second request from the same process updates the same file.
                assert_eq!(limit_cpu_latency(0), Step::Done);
                assert_eq!(
                    crate::probe::SystemInfo::probe().cpu_latency_limit_us,
                    Some(0)
                );
            }
            Step::Failed { errno, .. } => assert!(errno.is_some()),
            Step::NotRequested => unreachable!(),
        }
    }

    #[test]
    fn an_invalid_cpu_or_priority_is_reported_not_panicked() {
        let cfg = RtConfig {
            priority: 0,
            cpu: Some(100_000),
            lock_memory: false,
            prefault_stack_bytes: 0,
            ..RtConfig::default()
        };
        let r = std::thread::spawn(move || apply_current_thread(&cfg))
            .join()
            .unwrap();
        assert!(
            matches!(
                r.affinity,
                Step::Failed {
                    errno: Some(22),
                    ..
                }
            ),
            "{:?}",
            r.affinity
        );
        assert!(
            matches!(
                r.scheduling,
                Step::Failed {
                    errno: Some(22),
                    ..
                }
            ),
            "{:?}",
            r.scheduling
        );
        assert_eq!(r.prefault_stack, Step::NotRequested);
    }
}
