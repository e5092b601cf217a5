//! A signal handler interrupting the sleep must not cut the period short: the sleep is
//! resumed to the same absolute deadline.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use ehs_rt::PeriodicTimer;
use nix::sys::pthread::{pthread_kill, pthread_self};
use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};

static HANDLED: AtomicU32 = AtomicU32::new(0);

extern "C" fn on_sigusr1(_: libc::c_int) {
    HANDLED.fetch_add(1, Ordering::Relaxed);
}

#[test]
fn interrupted_sleeps_resume_to_the_same_deadline() {
    const PERIOD_NS: u64 = 20_000_000;
    // No SA_RESTART: clock_nanosleep returns EINTR after the handler (it is never
    // restarted by the kernel anyway).
    let action = SigAction::new(
        SigHandler::Handler(on_sigusr1),
        SaFlags::empty(),
        SigSet::empty(),
    );
    // SAFETY: the handler only touches an atomic.
    unsafe { sigaction(Signal::SIGUSR1, &action) }.unwrap();

    let (tx, rx) = mpsc::channel();
    let waiter = thread::spawn(move || {
        tx.send(pthread_self()).unwrap();
        let mut timer = PeriodicTimer::start(PERIOD_NS).unwrap();
        let wakes: Vec<_> = (0..10).map(|_| timer.wait().unwrap()).collect();
        (wakes, timer.interruptions())
    });
    let tid = rx.recv().unwrap();
    // 20 signals over ~100 ms; the waiter lives at least 10 periods (200 ms).
    for _ in 0..20 {
        pthread_kill(tid, Signal::SIGUSR1).unwrap();
        thread::sleep(Duration::from_millis(5));
    }
    let (wakes, interruptions) = waiter.join().unwrap();

    assert!(HANDLED.load(Ordering::Relaxed) > 0);
    assert!(interruptions > 0, "no sleep was interrupted");
    let origin = wakes[0].deadline_ns;
    for w in &wakes {
        assert!(
            w.woke_ns >= w.deadline_ns,
            "woke before its deadline: {w:?}"
        );
        assert_eq!((w.deadline_ns - origin) % PERIOD_NS, 0, "{w:?}");
    }
}
