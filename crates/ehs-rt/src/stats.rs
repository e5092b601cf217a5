//! Cycle statistics: fixed-size deadline counters on the RT thread, and latency
//! histograms off it, fed through a wait-free single-producer single-consumer ring.

use hdrhistogram::Histogram;
use rtrb::{Consumer, Producer, RingBuffer};
use serde::Serialize;

use crate::timer::Wake;
/// Percentiles of a set of durations, µs: the one latency type of every output.
pub use ehs_telemetry::Percentiles;

/// Deadline bookkeeping kept on the RT thread. Fixed size; never allocates.
#[derive(Clone, Debug)]
pub struct CycleStats {
    counters: CycleCounters,
    fault_after: u32,
}

/// A snapshot of [`CycleStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct CycleCounters {
    /// Wake-ups recorded.
    pub cycles: u64,
    /// Cycles whose work ended after the following deadline.
    pub overruns: u64,
    /// Deadlines skipped in total (an overrun skips one or more).
    pub missed_deadlines: u64,
    /// Deadlines missed since the last on-time cycle.
    pub consecutive_missed: u32,
    /// The longest run of consecutive missed deadlines so far.
    pub worst_consecutive_missed: u32,
    /// Wake-ups at which the deadline-fault threshold was reached.
    pub deadline_faults: u64,
    /// Largest wake-up latency, ns.
    pub max_latency_ns: u64,
    /// Largest cycle execution time, ns.
    pub max_exec_ns: u64,
}

/// The verdict on one wake-up's deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Deadline {
    /// The previous cycle ended in time.
    Met,
    /// Deadlines were missed, fewer in a row than the fault threshold.
    Missed {
        /// Deadlines missed in a row, this one included.
        consecutive: u32,
    },
    /// The threshold of consecutive missed deadlines is reached: a deadline fault.
    Fault {
        /// Deadlines missed in a row, this one included.
        consecutive: u32,
    },
}

impl CycleStats {
    /// Counters that report [`Deadline::Fault`] once `fault_after` deadlines in a row
    /// are missed (`RtConfig::max_consecutive_overruns`; 0 is treated as 1).
    pub fn new(fault_after: u32) -> Self {
        Self {
            counters: CycleCounters::default(),
            fault_after: fault_after.max(1),
        }
    }

    /// Records one wake-up and judges its deadline.
    pub fn record(&mut self, wake: &Wake) -> Deadline {
        let c = &mut self.counters;
        c.cycles += 1;
        c.max_latency_ns = c.max_latency_ns.max(wake.latency_ns);
        c.max_exec_ns = c.max_exec_ns.max(wake.exec_ns);
        if !wake.overrun() {
            c.consecutive_missed = 0;
            return Deadline::Met;
        }
        c.overruns += 1;
        c.missed_deadlines += u64::from(wake.missed_periods);
        c.consecutive_missed = c.consecutive_missed.saturating_add(wake.missed_periods);
        c.worst_consecutive_missed = c.worst_consecutive_missed.max(c.consecutive_missed);
        let consecutive = c.consecutive_missed;
        if consecutive >= self.fault_after {
            c.deadline_faults += 1;
            Deadline::Fault { consecutive }
        } else {
            Deadline::Missed { consecutive }
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> CycleCounters {
        self.counters
    }
}

/// One cycle's timing, as shipped from the RT thread to the recorder. `Copy`, 24 bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleSample {
    /// Cycle number (1 for the first wake-up); gaps reveal dropped samples.
    pub cycle: u64,
    /// Wake-up latency, ns (saturated at `u32::MAX`, 4.29 s).
    pub latency_ns: u32,
    /// Execution time of the previous cycle, ns (saturated at `u32::MAX`).
    pub exec_ns: u32,
    /// Deadlines skipped before this wake-up.
    pub missed_periods: u32,
    /// The spread of the cycle's valve commands: from the first joint's send to the
    /// last's on the wall clock, ns (0 for one joint; saturated at `u32::MAX`).
    pub command_skew_ns: u32,
}

impl CycleSample {
    /// The sample of wake-up `wake`, the `cycle`-th.
    pub fn new(cycle: u64, wake: &Wake) -> Self {
        Self {
            cycle,
            latency_ns: saturate(wake.latency_ns),
            exec_ns: saturate(wake.exec_ns),
            missed_periods: wake.missed_periods,
            command_skew_ns: 0,
        }
    }
}

fn saturate(ns: u64) -> u32 {
    u32::try_from(ns).unwrap_or(u32::MAX)
}

/// A sample ring could not be created.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ChannelError {
    /// The ring needs room for at least one sample.
    #[error("sample ring capacity must be at least 1")]
    ZeroCapacity,
    /// The histogram could not be created.
    #[error("cannot create the latency histogram: {0}")]
    Histogram(String),
}

/// Creates the ring between the RT thread's [`SampleSink`] and a non-RT
/// [`SampleRecorder`], with room for `capacity` samples. Allocates (start-up only).
pub fn sample_channel(capacity: usize) -> Result<(SampleSink, SampleRecorder), ChannelError> {
    if capacity == 0 {
        return Err(ChannelError::ZeroCapacity);
    }
    let histogram = || {
        // 1 ns .. 4.29 s at 3 significant digits (0.1 %): fixed size, never resizes.
        Histogram::<u64>::new_with_bounds(1, u64::from(u32::MAX), 3)
            .map_err(|e| ChannelError::Histogram(format!("{e:?}")))
    };
    let (latency, exec, command_skew) = (histogram()?, histogram()?, histogram()?);
    let (producer, consumer) = RingBuffer::new(capacity);
    Ok((
        SampleSink {
            producer,
            dropped: 0,
        },
        SampleRecorder {
            consumer,
            latency,
            exec,
            command_skew,
            received: 0,
            lost: 0,
            last_cycle: 0,
        },
    ))
}

/// The RT side of the sample ring: wait-free, allocation-free.
pub struct SampleSink {
    producer: Producer<CycleSample>,
    dropped: u64,
}

impl SampleSink {
    /// Queues `sample`; if the ring is full the sample is dropped and counted.
    /// Never blocks. Returns whether the sample was queued.
    pub fn push(&mut self, sample: CycleSample) -> bool {
        match self.producer.push(sample) {
            Ok(()) => true,
            Err(_) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Samples dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The non-RT side of the sample ring: records samples into latency histograms.
pub struct SampleRecorder {
    consumer: Consumer<CycleSample>,
    latency: Histogram<u64>,
    exec: Histogram<u64>,
    command_skew: Histogram<u64>,
    received: u64,
    lost: u64,
    last_cycle: u64,
}

impl SampleRecorder {
    /// Records every queued sample; returns how many. Call it periodically from a
    /// non-RT thread, often enough that the ring does not fill.
    pub fn drain(&mut self) -> usize {
        let mut n = 0;
        while let Ok(sample) = self.consumer.pop() {
            self.latency.saturating_record(u64::from(sample.latency_ns));
            self.exec.saturating_record(u64::from(sample.exec_ns));
            self.command_skew
                .saturating_record(u64::from(sample.command_skew_ns));
            self.lost += sample.cycle.saturating_sub(self.last_cycle + 1);
            self.last_cycle = sample.cycle;
            n += 1;
        }
        self.received += n as u64;
        n
    }

    /// Percentiles of the wake-up latencies recorded so far.
    pub fn latency(&self) -> Percentiles {
        percentiles(&self.latency)
    }

    /// Percentiles of the execution times recorded so far.
    pub fn exec_time(&self) -> Percentiles {
        percentiles(&self.exec)
    }

    /// Percentiles of the command skews (first to last joint's send) recorded so far.
    pub fn command_skew(&self) -> Percentiles {
        percentiles(&self.command_skew)
    }

    /// Samples recorded so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Samples missing from the cycle sequence (dropped by the RT side).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Whether the [`SampleSink`] was dropped (no more samples will come).
    pub fn is_abandoned(&self) -> bool {
        self.consumer.is_abandoned()
    }
}

/// The percentiles of a histogram of ns, µs (zeros when it is empty).
fn percentiles(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    let us = |ns: u64| ns as f64 / 1e3;
    Percentiles {
        p50: us(h.value_at_quantile(0.50)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wake(latency_ns: u64, exec_ns: u64, missed_periods: u32) -> Wake {
        Wake {
            deadline_ns: 0,
            woke_ns: latency_ns,
            latency_ns,
            exec_ns,
            missed_periods,
        }
    }

    #[test]
    fn on_time_cycles_only_update_maxima() {
        let mut s = CycleStats::new(2);
        assert_eq!(s.record(&wake(10_000, 200_000, 0)), Deadline::Met);
        assert_eq!(s.record(&wake(30_000, 100_000, 0)), Deadline::Met);
        let c = s.counters();
        assert_eq!((c.cycles, c.overruns, c.missed_deadlines), (2, 0, 0));
        assert_eq!((c.max_latency_ns, c.max_exec_ns), (30_000, 200_000));
    }

    #[test]
    fn consecutive_misses_reach_the_fault_threshold() {
        let mut s = CycleStats::new(2);
        assert_eq!(
            s.record(&wake(0, 0, 1)),
            Deadline::Missed { consecutive: 1 }
        );
        assert_eq!(s.record(&wake(0, 0, 1)), Deadline::Fault { consecutive: 2 });
        assert_eq!(s.record(&wake(0, 0, 0)), Deadline::Met);
        assert_eq!(
            s.record(&wake(0, 0, 1)),
            Deadline::Missed { consecutive: 1 }
        );
        let c = s.counters();
        assert_eq!(
            (c.overruns, c.missed_deadlines, c.deadline_faults),
            (3, 3, 1)
        );
        assert_eq!((c.consecutive_missed, c.worst_consecutive_missed), (1, 2));
    }

    #[test]
    fn one_overrun_that_skips_two_deadlines_is_a_fault() {
        let mut s = CycleStats::new(2);
        assert_eq!(s.record(&wake(0, 0, 2)), Deadline::Fault { consecutive: 2 });
        let mut lenient = CycleStats::new(3);
        assert_eq!(
            lenient.record(&wake(0, 0, 2)),
            Deadline::Missed { consecutive: 2 }
        );
    }

    #[test]
    fn zero_threshold_faults_on_the_first_miss() {
        let mut s = CycleStats::new(0);
        assert_eq!(s.record(&wake(0, 0, 1)), Deadline::Fault { consecutive: 1 });
    }

    #[test]
    fn samples_saturate_to_u32() {
        let s = CycleSample::new(7, &wake(5_000_000_000, 12, 3));
        assert_eq!(
            s,
            CycleSample {
                cycle: 7,
                latency_ns: u32::MAX,
                exec_ns: 12,
                missed_periods: 3,
                command_skew_ns: 0,
            }
        );
        assert_eq!(std::mem::size_of::<CycleSample>(), 24);
    }

    #[test]
    fn recorder_summarises_percentiles() {
        let (mut sink, mut rec) = sample_channel(2000).unwrap();
        // 1000 latencies of 1..=1000 us; exec time a constant 50 us.
        for i in 1..=1000u64 {
            assert!(sink.push(CycleSample::new(i, &wake(i * 1000, 50_000, 0))));
        }
        assert_eq!(rec.drain(), 1000);
        let l = rec.latency();
        assert_eq!(rec.received(), 1000);
        let close = |got: f64, want: f64| (got - want).abs() <= want * 2e-3;
        assert!(close(l.p50, 500.0), "{l}");
        assert!(close(l.p99, 990.0), "{l}");
        assert!(close(l.p999, 999.0), "{l}");
        assert!(close(l.max, 1000.0), "{l}");
        let e = rec.exec_time();
        assert!(close(e.p50, 50.0) && close(e.max, 50.0), "{e}");
        assert_eq!(rec.command_skew().max, 0.0, "one joint: no skew");
        assert_eq!((rec.received(), rec.lost()), (1000, 0));
    }

    #[test]
    fn the_command_skew_has_its_own_percentiles() {
        let (mut sink, mut rec) = sample_channel(200).unwrap();
        for i in 1..=100u64 {
            let sample = CycleSample {
                command_skew_ns: u32::try_from(i * 100).unwrap(),
                ..CycleSample::new(i, &wake(1000, 2000, 0))
            };
            assert!(sink.push(sample));
        }
        rec.drain();
        let s = rec.command_skew();
        let close = |got: f64, want: f64| (got - want).abs() <= want * 2e-3;
        assert!(
            close(s.p50, 5.0) && close(s.p99, 9.9) && close(s.max, 10.0),
            "{s}"
        );
        assert!(close(rec.latency().max, 1.0), "the latency is apart");
    }

    #[test]
    fn a_full_ring_drops_and_counts_without_blocking() {
        let (mut sink, mut rec) = sample_channel(4).unwrap();
        let pushed = (1..=10u64)
            .filter(|&i| sink.push(CycleSample::new(i, &wake(1000, 0, 0))))
            .count();
        assert_eq!(pushed, 4);
        assert_eq!(sink.dropped(), 6);
        assert_eq!(rec.drain(), 4);
        // The RT side skips to cycle 11 after the drops: the gap is counted as lost.
        assert!(sink.push(CycleSample::new(11, &wake(1000, 0, 0))));
        assert_eq!(rec.drain(), 1);
        assert_eq!(rec.lost(), 6);
        assert!(!rec.is_abandoned());
        drop(sink);
        assert!(rec.is_abandoned());
    }

    #[test]
    fn empty_recorder_and_zero_capacity() {
        let (_sink, rec) = sample_channel(1).unwrap();
        assert_eq!(rec.latency(), Percentiles::default());
        assert!(matches!(sample_channel(0), Err(ChannelError::ZeroCapacity)));
    }
}
