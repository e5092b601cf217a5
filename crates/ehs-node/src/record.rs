//! Recording without blocking the real-time loop: the loop pushes fixed-size
//! entries into a wait-free ring; a writer thread formats and writes them.
//!
//! [`RecordingBus`] logs every frame a [`CanBus`] receives or sends, and
//! [`candump_line`] writes the candump log format
//! `(seconds.micros) iface ID#HEXDATA` that `canplayer` and cantools read.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use ehs_can::{BusError, BusState, CanBus, Frame};
use rtrb::{Consumer, Producer, RingBuffer};

/// Entries a ring holds: 65536 frames are about 30 s of both 1 kHz streams.
pub const RING_CAPACITY: usize = 1 << 16;

/// How long the writer sleeps when its ring is empty.
const WRITER_IDLE: Duration = Duration::from_millis(5);

/// One frame on the bus, with the monotonic time the node saw it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Logged {
    /// Monotonic time (the `now` of the step that sent or received it).
    pub at: Duration,
    /// The frame.
    pub frame: Frame,
}

/// A [`CanBus`] that logs every frame it receives or successfully sends.
#[derive(Debug)]
pub struct RecordingBus<B> {
    inner: B,
    now: Duration,
    sink: Option<Producer<Logged>>,
    lost: u64,
}

impl<B: CanBus> RecordingBus<B> {
    /// Wraps `inner`; with `sink` `None` it only passes frames through.
    pub fn new(inner: B, sink: Option<Producer<Logged>>) -> Self {
        Self {
            inner,
            now: Duration::ZERO,
            sink,
            lost: 0,
        }
    }

    /// Sets the time stamped on the frames logged from now on.
    pub fn set_now(&mut self, now: Duration) {
        self.now = now;
    }

    /// Frames not logged because the ring was full.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Stops logging: drops the ring's producer so that the writer finishes.
    pub fn close(&mut self) {
        self.sink = None;
    }

    fn log(&mut self, frame: &Frame) {
        if let Some(sink) = &mut self.sink
            && sink
                .push(Logged {
                    at: self.now,
                    frame: *frame,
                })
                .is_err()
        {
            self.lost += 1;
        }
    }
}

impl<B: CanBus> CanBus for RecordingBus<B> {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        let received = self.inner.try_recv()?;
        if let Some(frame) = &received {
            self.log(frame);
        }
        Ok(received)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        self.log(frame);
        Ok(())
    }

    fn state(&self) -> BusState {
        self.inner.state()
    }
}

/// Maps monotonic times to wall-clock times, fixed at creation so that the
/// log's timestamps never jump.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WallClock {
    monotonic: Duration,
    wall: Duration,
}

impl WallClock {
    /// `monotonic` corresponds to the wall clock's now.
    pub fn anchored(monotonic: Duration) -> Self {
        let wall = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        Self { monotonic, wall }
    }

    /// The wall-clock time (since the Unix epoch) of monotonic time `at`.
    pub fn wall(&self, at: Duration) -> Duration {
        match at.checked_sub(self.monotonic) {
            Some(after) => self.wall + after,
            None => self.wall.saturating_sub(self.monotonic - at),
        }
    }
}

/// Writes one candump log line: `(seconds.micros) iface ID#HEXDATA`.
pub fn candump_line(
    out: &mut impl Write,
    wall: Duration,
    iface: &str,
    frame: &Frame,
) -> io::Result<()> {
    writeln!(
        out,
        "({}.{:06}) {iface} {frame}",
        wall.as_secs(),
        wall.subsec_micros()
    )
}

/// A writer thread draining one ring into a file.
#[derive(Debug)]
pub struct Writer {
    path: PathBuf,
    thread: JoinHandle<io::Result<u64>>,
}

impl Writer {
    /// Creates `path`, writes `header` (if any), then spawns the thread that
    /// writes every entry pushed into the returned producer with `format`,
    /// until the producer is dropped.
    pub fn spawn<T, F>(
        path: &Path,
        header: Option<&str>,
        format: F,
    ) -> anyhow::Result<(Producer<T>, Self)>
    where
        T: Send + 'static,
        F: Fn(&mut BufWriter<File>, &T) -> io::Result<()> + Send + 'static,
    {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut out = BufWriter::new(file);
        if let Some(header) = header {
            writeln!(out, "{header}")
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        let (producer, consumer) = RingBuffer::new(RING_CAPACITY);
        let thread = std::thread::Builder::new()
            .name("writer".into())
            .spawn(move || drain(consumer, out, format))
            .context("cannot start the writer thread")?;
        Ok((
            producer,
            Self {
                path: path.to_owned(),
                thread,
            },
        ))
    }

    /// Waits for the thread (after the producer was dropped) and returns the
    /// number of entries written.
    pub fn finish(self) -> anyhow::Result<u64> {
        let path = self.path;
        match self.thread.join() {
            Ok(written) => written.with_context(|| format!("cannot write {}", path.display())),
            Err(_) => anyhow::bail!("the writer of {} panicked", path.display()),
        }
    }
}

fn drain<T, F>(mut ring: Consumer<T>, mut out: BufWriter<File>, format: F) -> io::Result<u64>
where
    F: Fn(&mut BufWriter<File>, &T) -> io::Result<()>,
{
    let mut written = 0;
    loop {
        let abandoned = ring.is_abandoned();
        let mut any = false;
        while let Ok(entry) = ring.pop() {
            format(&mut out, &entry)?;
            written += 1;
            any = true;
        }
        if abandoned {
            break;
        }
        if !any {
            out.flush()?;
            std::thread::sleep(WRITER_IDLE);
        }
    }
    out.flush()?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_can::MemoryBus;

    #[test]
    fn candump_lines_have_six_digit_microseconds() {
        let frame: Frame = "101#0011223344556677".parse().expect("valid");
        let mut out = Vec::new();
        candump_line(
            &mut out,
            Duration::new(1_712_345_678, 1_234_567),
            "vcan0",
            &frame,
        )
        .expect("write");
        assert_eq!(
            String::from_utf8(out).expect("utf-8"),
            "(1712345678.001234) vcan0 101#0011223344556677\n"
        );
    }

    #[test]
    fn wall_clock_follows_monotonic_time() {
        let clock = WallClock::anchored(Duration::from_secs(100));
        let base = clock.wall(Duration::from_secs(100));
        assert_eq!(
            clock.wall(Duration::from_millis(100_250)) - base,
            Duration::from_millis(250)
        );
        assert_eq!(
            base - clock.wall(Duration::from_secs(99)),
            Duration::from_secs(1)
        );
        assert!(
            base > Duration::from_secs(1_600_000_000),
            "a plausible date"
        );
    }

    #[test]
    fn the_recording_bus_logs_both_directions_in_order() {
        let (a, mut b) = MemoryBus::pair(8);
        let dir = std::env::temp_dir().join(format!("ehs-node-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("out.log");
        let clock = WallClock::anchored(Duration::ZERO);
        let (producer, writer) = Writer::spawn(&path, None, move |out, e: &Logged| {
            candump_line(out, clock.wall(e.at), "mem0", &e.frame)
        })
        .expect("writer");
        let mut bus = RecordingBus::new(a, Some(producer));
        let out: Frame = "100#01".parse().expect("valid");
        let back: Frame = "101#02".parse().expect("valid");
        bus.set_now(Duration::from_millis(1));
        bus.send(&out).expect("room");
        b.send(&back).expect("room");
        bus.set_now(Duration::from_millis(3));
        assert_eq!(bus.try_recv(), Ok(Some(back)));
        assert_eq!(bus.try_recv(), Ok(None));
        bus.close();
        assert_eq!(writer.finish().expect("written"), 2);
        let text = std::fs::read_to_string(&path).expect("read");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert!(lines[0].ends_with(") mem0 100#01"), "{}", lines[0]);
        assert!(lines[1].ends_with(") mem0 101#02"), "{}", lines[1]);
        let stamp = |line: &str| -> f64 {
            line[1..line.find(')').expect("stamp")]
                .parse()
                .expect("seconds")
        };
        let gap = stamp(lines[1]) - stamp(lines[0]);
        assert!((gap - 0.002).abs() < 1.5e-6, "{gap}");
        assert_eq!(bus.lost(), 0);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
