//! Fault injection on the node's transmissions, for tests of the receiving
//! side. Every option acts on the `Sensor` stream (the 1 kHz frames the
//! controller checks), except `silent_after`, which silences every stream.

use std::time::Duration;

use ehs_protocol::{ProtocolConfig, RawFrame, SensorFrame};

/// Largest angle the sensor frame can carry, rad (raw 32767); used as the
/// out-of-range value (188 deg, beyond any hip trajectory's ±120 deg).
pub const OUT_OF_RANGE_ANGLE_RAD: f64 = 3.2767;

/// Which wrong angle value the node reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BadAngleKind {
    /// A correctly encoded but implausible angle ([`OUT_OF_RANGE_ANGLE_RAD`]).
    OutOfRange,
    /// The NaN code 0x8000 ("invalid"), without a fault status bit.
    Invalid,
}

/// A wrong angle reported from a given time on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadAngle {
    /// The value.
    pub kind: BadAngleKind,
    /// Node time from which on it is reported.
    pub after: Duration,
}

/// The faults to inject; the default injects none. Times are node time
/// (since the node started).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FaultConfig {
    /// Drop every Nth sensor frame (0 = off); its counter value is skipped,
    /// as for a frame lost on the bus.
    pub drop_every: u32,
    /// Drop each sensor frame with this probability (0 = off).
    pub drop_fraction: f64,
    /// Seed of the random choices (drops, jitter).
    pub seed: u64,
    /// From this time on every sensor frame repeats the alive counter of the
    /// first frame sent then (fresh data, frozen counter, valid CRC).
    pub freeze_counter_after: Option<Duration>,
    /// Flip bit 0 of the CRC of every Nth sensor frame (0 = off).
    pub corrupt_crc_every: u32,
    /// Delay each sensor frame by a random time up to this (in whole node
    /// steps; at most the sensor period less one step).
    pub jitter: Duration,
    /// From this time on send nothing at all (the node keeps running).
    pub silent_after: Option<Duration>,
    /// Report a wrong angle.
    pub bad_angle: Option<BadAngle>,
}

/// A rejected fault option: which and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{option}: {reason}")]
pub struct InvalidFault {
    /// The option (its command-line flag).
    pub option: &'static str,
    /// Why.
    pub reason: String,
}

impl FaultConfig {
    /// Checks the options against the sensor period and the node step.
    pub fn validate(&self, sensor_period: Duration, step: Duration) -> Result<(), InvalidFault> {
        if !(0.0..=1.0).contains(&self.drop_fraction) {
            return Err(InvalidFault {
                option: "--drop-fraction",
                reason: format!("must be in 0..=1, got {}", self.drop_fraction),
            });
        }
        if self.jitter + step > sensor_period {
            return Err(InvalidFault {
                option: "--jitter-us",
                reason: format!(
                    "must be at most the sensor period less one node step ({} us), got {} us",
                    sensor_period.saturating_sub(step).as_micros(),
                    self.jitter.as_micros()
                ),
            });
        }
        Ok(())
    }
}

/// What the injector did, per kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Sensor frames dropped (every Nth or at random).
    pub dropped: u64,
    /// Sensor frames sent with a corrupted CRC.
    pub corrupted: u64,
    /// Sensor frames sent with the frozen counter.
    pub frozen: u64,
    /// Sensor frames sent late (jitter).
    pub delayed: u64,
    /// Sensor frames with a wrong angle.
    pub bad_values: u64,
    /// Frames of any stream not sent because the node was silent.
    pub silenced: u64,
}

/// What to do with an outgoing sensor frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Outgoing {
    Send(RawFrame),
    Drop,
    /// Send when the node time reaches the given time.
    Delay(RawFrame, Duration),
}

/// Applies a [`FaultConfig`] (state, randomness and counts).
#[derive(Clone, Debug)]
pub(crate) struct FaultInjector {
    cfg: FaultConfig,
    step: Duration,
    rng: SplitMix64,
    sensor_frames: u64,
    frozen_counter: Option<u8>,
    stats: FaultStats,
}

impl FaultInjector {
    /// An injector for a node stepping every `step` (delays are whole steps).
    pub(crate) fn new(cfg: FaultConfig, step: Duration) -> Self {
        Self {
            cfg,
            step,
            rng: SplitMix64(cfg.seed),
            sensor_frames: 0,
            frozen_counter: None,
            stats: FaultStats::default(),
        }
    }

    pub(crate) fn stats(&self) -> FaultStats {
        self.stats
    }

    /// Whether the node sends nothing at node time `t`; counts the frame.
    pub(crate) fn silenced(&mut self, t: Duration) -> bool {
        let silent = self.cfg.silent_after.is_some_and(|after| t >= after);
        if silent {
            self.stats.silenced += 1;
        }
        silent
    }

    /// The sensor values to encode at node time `t`.
    pub(crate) fn sensor_values(&mut self, t: Duration, mut frame: SensorFrame) -> SensorFrame {
        if let Some(bad) = self.cfg.bad_angle.filter(|b| t >= b.after) {
            frame.angle_rad = match bad.kind {
                BadAngleKind::OutOfRange => Some(OUT_OF_RANGE_ANGLE_RAD),
                BadAngleKind::Invalid => None,
            };
            self.stats.bad_values += 1;
        }
        frame
    }

    /// The fate of an encoded sensor frame at node time `t`.
    pub(crate) fn sensor_frame(
        &mut self,
        t: Duration,
        mut frame: RawFrame,
        cfg: &ProtocolConfig,
    ) -> Outgoing {
        self.sensor_frames += 1;
        let n = self.sensor_frames;
        if self
            .cfg
            .freeze_counter_after
            .is_some_and(|after| t >= after)
        {
            let frozen = *self.frozen_counter.get_or_insert(frame.data[1] & 0x0F);
            frame.data[1] = (frame.data[1] & 0xF0) | frozen;
            // The sensor ID belongs to a stream, so resealing cannot fail.
            if frame.reseal(cfg).is_ok() {
                self.stats.frozen += 1;
            }
        }
        if every(n, self.cfg.corrupt_crc_every) {
            frame.data[0] ^= 0x01;
            self.stats.corrupted += 1;
        }
        let random_drop = self.cfg.drop_fraction > 0.0 && self.rng.unit() < self.cfg.drop_fraction;
        if every(n, self.cfg.drop_every) || random_drop {
            self.stats.dropped += 1;
            return Outgoing::Drop;
        }
        let max_steps = (self.cfg.jitter.as_nanos() / self.step.as_nanos()) as u64;
        if max_steps > 0 {
            let steps = self.rng.below(max_steps + 1);
            if steps > 0 {
                self.stats.delayed += 1;
                return Outgoing::Delay(frame, t + self.step * steps as u32);
            }
        }
        Outgoing::Send(frame)
    }
}

/// Whether the `n`th event (from 1) is one of every `period`th (0 = never).
fn every(n: u64, period: u32) -> bool {
    period != 0 && n % u64::from(period) == 0
}

/// SplitMix64: a small, fast, seedable generator (not cryptographic).
#[derive(Clone, Debug)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..bound (bound > 0).
    fn below(&mut self, bound: u64) -> u64 {
        self.next_u64() % bound
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehs_protocol::{Message, SensorStatus, decode, encode};

    const STEP: Duration = Duration::from_micros(100);

    fn cfg() -> ProtocolConfig {
        ProtocolConfig::new(0.01)
    }

    fn frame(counter: u8) -> RawFrame {
        let msg = Message::Sensor(SensorFrame {
            status: SensorStatus::default(),
            angle_rad: Some(0.5),
            p1_pa: Some(5e6),
            p2_pa: Some(5e6),
        });
        encode(&msg, counter, &cfg()).expect("encodes")
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn no_faults_pass_every_frame_unchanged() {
        let mut f = FaultInjector::new(FaultConfig::default(), STEP);
        for c in 0..50 {
            assert_eq!(
                f.sensor_frame(ms(u64::from(c)), frame(c % 16), &cfg()),
                Outgoing::Send(frame(c % 16))
            );
        }
        assert!(!f.silenced(ms(1000)));
        assert_eq!(f.stats(), FaultStats::default());
    }

    #[test]
    fn every_nth_frame_is_dropped_or_corrupted() {
        let mut f = FaultInjector::new(
            FaultConfig {
                drop_every: 4,
                corrupt_crc_every: 3,
                ..FaultConfig::default()
            },
            STEP,
        );
        let fates: Vec<Outgoing> = (0..12)
            .map(|c| f.sensor_frame(ms(c), frame(c as u8), &cfg()))
            .collect();
        for (i, fate) in fates.iter().enumerate() {
            let n = i + 1;
            match fate {
                Outgoing::Drop => assert_eq!(n % 4, 0, "frame {n}"),
                Outgoing::Send(raw) => {
                    assert_ne!(n % 4, 0);
                    let bad_crc = decode(raw, &cfg()).is_err();
                    assert_eq!(bad_crc, n % 3 == 0, "frame {n}");
                }
                Outgoing::Delay(..) => panic!("no jitter configured"),
            }
        }
        assert_eq!(f.stats().dropped, 3);
        assert_eq!(
            f.stats().corrupted,
            4,
            "frame 12 is corrupted, then dropped"
        );
    }

    #[test]
    fn frozen_counter_repeats_with_a_valid_crc() {
        let mut f = FaultInjector::new(
            FaultConfig {
                freeze_counter_after: Some(ms(3)),
                ..FaultConfig::default()
            },
            STEP,
        );
        let counters: Vec<u8> = (0..8u8)
            .map(
                |c| match f.sensor_frame(ms(u64::from(c)), frame(c), &cfg()) {
                    Outgoing::Send(raw) => decode(&raw, &cfg()).expect("valid CRC").1,
                    other => panic!("unexpected {other:?}"),
                },
            )
            .collect();
        assert_eq!(counters, [0, 1, 2, 3, 3, 3, 3, 3]);
        assert_eq!(f.stats().frozen, 5);
    }

    #[test]
    fn random_drops_follow_the_fraction_and_the_seed() {
        let run = |seed| {
            let faults = FaultConfig {
                drop_fraction: 0.1,
                seed,
                ..FaultConfig::default()
            };
            let mut f = FaultInjector::new(faults, STEP);
            (0..10_000u64)
                .map(|n| f.sensor_frame(ms(n), frame((n % 16) as u8), &cfg()) == Outgoing::Drop)
                .collect::<Vec<bool>>()
        };
        let a = run(7);
        let dropped = a.iter().filter(|&&d| d).count();
        assert!((850..=1150).contains(&dropped), "{dropped} of 10000");
        assert_eq!(a, run(7), "same seed, same drops");
        assert_ne!(a, run(8));
    }

    #[test]
    fn jitter_delays_by_whole_steps_within_the_bound() {
        let faults = FaultConfig {
            jitter: Duration::from_micros(350),
            seed: 1,
            ..FaultConfig::default()
        };
        let mut f = FaultInjector::new(faults, STEP);
        let mut seen = [false; 4];
        for n in 0..400u64 {
            let t = ms(n);
            match f.sensor_frame(t, frame(0), &cfg()) {
                Outgoing::Send(_) => seen[0] = true,
                Outgoing::Delay(_, due) => {
                    let steps = (due - t).as_micros() / 100;
                    assert!((1..=3).contains(&steps), "{steps}");
                    seen[steps as usize] = true;
                }
                Outgoing::Drop => panic!("no drops configured"),
            }
        }
        assert_eq!(seen, [true; 4], "0..=3 steps all occur");
        let jitter = |us| FaultConfig {
            jitter: Duration::from_micros(us),
            ..FaultConfig::default()
        };
        assert!(jitter(900).validate(ms(1), STEP).is_ok());
        assert!(jitter(1000).validate(ms(1), STEP).is_err());
        assert!(
            jitter(100).validate(ms(1), ms(1)).is_err(),
            "1 ms steps: no jitter"
        );
        let fraction = FaultConfig {
            drop_fraction: 1.5,
            ..FaultConfig::default()
        };
        assert!(fraction.validate(ms(1), STEP).is_err());
    }

    #[test]
    fn silence_and_bad_angles_start_at_their_time() {
        let mut f = FaultInjector::new(
            FaultConfig {
                silent_after: Some(ms(10)),
                bad_angle: Some(BadAngle {
                    kind: BadAngleKind::Invalid,
                    after: ms(5),
                }),
                ..FaultConfig::default()
            },
            STEP,
        );
        let good = SensorFrame {
            status: SensorStatus::default(),
            angle_rad: Some(0.25),
            p1_pa: None,
            p2_pa: None,
        };
        assert_eq!(f.sensor_values(ms(4), good).angle_rad, Some(0.25));
        assert_eq!(f.sensor_values(ms(5), good).angle_rad, None);
        assert!(!f.silenced(ms(9)));
        assert!(f.silenced(ms(10)));
        assert_eq!((f.stats().bad_values, f.stats().silenced), (1, 1));
        let mut f = FaultInjector::new(
            FaultConfig {
                bad_angle: Some(BadAngle {
                    kind: BadAngleKind::OutOfRange,
                    after: ms(0),
                }),
                ..FaultConfig::default()
            },
            STEP,
        );
        let bad = f.sensor_values(ms(0), good);
        assert_eq!(bad.angle_rad, Some(OUT_OF_RANGE_ANGLE_RAD));
        let encoded = encode(&Message::Sensor(bad), 0, &cfg());
        assert!(encoded.is_ok(), "out-of-range is still encodable");
    }
}
