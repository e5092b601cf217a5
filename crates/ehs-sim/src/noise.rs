//! `--noise angle=STD[,pressure=STD]`: white Gaussian noise on the measured outputs, from
//! a seeded generator so that a run is deterministic and every controller of one compare
//! sees the same sequence.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Standard deviations of the measurement noise and the seed of its generator.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseSpec {
    /// On the measured angle, rad.
    pub angle_std_rad: f64,
    /// On the measured load pressure, Pa.
    pub pressure_std_pa: f64,
    /// Seed of the generator.
    pub seed: u64,
}

impl NoiseSpec {
    /// Parses `angle=1e-4,pressure=2e3` (either key may be left out; units rad and Pa).
    pub fn parse(spec: &str, seed: u64) -> Result<Self, String> {
        let mut out = Self {
            seed,
            ..Self::default()
        };
        for pair in spec.split(',').filter(|p| !p.trim().is_empty()) {
            let (key, value) = pair.split_once('=').ok_or_else(|| {
                format!("--noise: '{pair}' is not KEY=STD (angle=RAD, pressure=PA)")
            })?;
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("--noise: '{value}' for {key} is not a number"))?;
            if !v.is_finite() || v < 0.0 {
                return Err(format!(
                    "--noise: {key} must be a finite standard deviation >= 0, got {value}"
                ));
            }
            match key.trim() {
                "angle" if v <= 0.1 => out.angle_std_rad = v,
                "angle" => {
                    return Err(format!(
                        "--noise: angle={v} rad is beyond any sensor (at most 0.1 rad)"
                    ));
                }
                "pressure" if v <= 1.0e7 => out.pressure_std_pa = v,
                "pressure" => {
                    return Err(format!(
                        "--noise: pressure={v} Pa is beyond any sensor (at most 1e7 Pa)"
                    ));
                }
                other => {
                    return Err(format!(
                        "--noise: unknown key '{other}' (known: angle, pressure)"
                    ));
                }
            }
        }
        Ok(out)
    }

    /// True when no noise is added.
    pub fn is_off(&self) -> bool {
        self.angle_std_rad == 0.0 && self.pressure_std_pa == 0.0
    }

    /// A fresh generator of this noise (the same sequence for every call).
    pub fn source(&self) -> NoiseSource {
        NoiseSource {
            rng: ChaCha8Rng::seed_from_u64(self.seed),
            spec: *self,
        }
    }
}

/// Draws the noise of one run, one (angle, pressure) pair per period.
#[derive(Clone, Debug)]
pub struct NoiseSource {
    rng: ChaCha8Rng,
    spec: NoiseSpec,
}

impl NoiseSource {
    /// The next (angle rad, pressure Pa) noise pair; both drawn every period, so the
    /// angle noise does not depend on whether pressure noise is on.
    pub fn next_pair(&mut self) -> (f64, f64) {
        let a: f64 = StandardNormal.sample(&mut self.rng);
        let p: f64 = StandardNormal.sample(&mut self.rng);
        (a * self.spec.angle_std_rad, p * self.spec.pressure_std_pa)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_keys_and_rejects_nonsense() {
        let n = NoiseSpec::parse("angle=1e-4,pressure=2e3", 7).unwrap();
        assert_eq!((n.angle_std_rad, n.pressure_std_pa, n.seed), (1e-4, 2e3, 7));
        assert_eq!(
            NoiseSpec::parse("angle=1e-3", 0).unwrap().pressure_std_pa,
            0.0
        );
        for bad in [
            "angle",
            "angle=x",
            "angle=-1",
            "speed=1",
            "angle=NaN",
            "angle=1",
        ] {
            assert!(NoiseSpec::parse(bad, 0).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_sequence_with_the_given_spread() {
        let spec = NoiseSpec::parse("angle=1e-3", 3).unwrap();
        let (mut a, mut b) = (spec.source(), spec.source());
        let n = 20_000;
        let mut sq = 0.0;
        for _ in 0..n {
            let x = a.next_pair();
            assert_eq!(x, b.next_pair());
            assert_eq!(x.1, 0.0);
            sq += x.0 * x.0;
        }
        let std = (sq / f64::from(n)).sqrt();
        assert!((std - 1e-3).abs() < 3e-5, "{std}");
        let other = NoiseSpec { seed: 4, ..spec }.source().next_pair();
        assert_ne!(other, spec.source().next_pair());
    }
}
