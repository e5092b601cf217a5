//! `--mismatch KEY=FACTOR,...`: scale `[plant]` keys of the simulated plant only (the
//! controller keeps its configured model). `dead_time_s` scales the simulated plant's
//! dead time, which may then be any value, not only whole periods.

use ehs_model::PlantParams;

/// One `KEY=FACTOR` pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Factor {
    /// A numeric `[plant]` key, e.g. `beta_e`.
    pub key: String,
    /// The multiplier.
    pub factor: f64,
}

/// The key that scales the simulated plant's dead time.
pub const DEAD_TIME_KEY: &str = "dead_time_s";

/// Parses `beta_e=0.7,J=1.2`; the keys are checked when applied.
pub fn parse(spec: &str) -> Result<Vec<Factor>, String> {
    let factors = spec
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|pair| {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| format!("mismatch entry '{pair}' is not KEY=FACTOR"))?;
            let factor: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("mismatch factor '{value}' for {key} is not a number"))?;
            if !factor.is_finite() || factor <= 0.0 {
                return Err(format!(
                    "mismatch factor for {key} must be finite and > 0, got {value}"
                ));
            }
            Ok(Factor {
                key: key.trim().to_owned(),
                factor,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    for (i, f) in factors.iter().enumerate() {
        if factors[..i].iter().any(|g| g.key == f.key) {
            return Err(format!("--mismatch names {} twice", f.key));
        }
    }
    Ok(factors)
}

/// The factor on the dead time (1 if none is given).
pub fn dead_time_factor(factors: &[Factor]) -> f64 {
    factors
        .iter()
        .find(|f| f.key == DEAD_TIME_KEY)
        .map_or(1.0, |f| f.factor)
}

/// Why a key cannot be mismatched on `params`, if it cannot: the simulated plant does
/// not use it at all.
fn unused(key: &str, params: &PlantParams) -> Option<String> {
    match key {
        "rated_current" => Some(
            "rated_current only scales the CAN current set point; the simulated plant \
             does not use it (mismatch current_limit or Kv instead)"
                .into(),
        ),
        "tau_v" if !params.valve_lag => Some(
            "tau_v acts only with valve_lag = true, which this plant does not have (set \
             it in a --plant file)"
                .into(),
        ),
        _ => None,
    }
}

/// Returns `params` with each factor's key multiplied, except `dead_time_s` (see
/// [`dead_time_factor`]: the caller applies it to the plant's dead time); rejects
/// unknown, non-numeric or unused keys and results that fail validation.
pub fn apply(params: &PlantParams, factors: &[Factor]) -> Result<PlantParams, String> {
    let mut table = toml::Table::try_from(params).map_err(|e| e.to_string())?;
    for f in factors.iter().filter(|f| f.key != DEAD_TIME_KEY) {
        if let Some(why) = unused(&f.key, params) {
            return Err(format!("--mismatch {}: {why}", f.key));
        }
        let known = table.keys().cloned().collect::<Vec<_>>().join(", ");
        match table.get_mut(&f.key) {
            Some(toml::Value::Float(v)) => *v *= f.factor,
            Some(_) => {
                return Err(format!(
                    "[plant] {} is not a number and cannot be scaled",
                    f.key
                ));
            }
            None => {
                return Err(format!(
                    "unknown [plant] key '{}' in --mismatch (known: {})",
                    f.key, known
                ));
            }
        }
    }
    let scaled: PlantParams = table
        .try_into()
        .map_err(|e: toml::de::Error| e.to_string())?;
    scaled.validate().map_err(|e| {
        format!(
            "mismatched plant is invalid: [plant] {}: {}",
            e.key, e.reason
        )
    })?;
    Ok(scaled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_the_named_keys_only() {
        let base = PlantParams::default();
        let f = parse("beta_e=0.7,J=1.2,Ci=3,Ce=3,gravity_torque=1.2,B=1.5").unwrap();
        let p = apply(&base, &f).unwrap();
        assert!((p.beta_e - 0.7 * base.beta_e).abs() < 1.0);
        assert!((p.J - 1.2).abs() < 1e-12);
        assert!((p.Ci - 4.5e-13).abs() < 1e-25);
        assert!((p.B - 7.5).abs() < 1e-12);
        assert_eq!(p.Ps, base.Ps);
    }

    #[test]
    fn the_dead_time_factor_is_returned_not_applied() {
        let base = PlantParams {
            dead_time_s: 0.1,
            ..PlantParams::default()
        };
        let f = parse("dead_time_s=1.05,Kv=0.8").unwrap();
        assert_eq!(dead_time_factor(&f), 1.05);
        let p = apply(&base, &f).unwrap();
        assert_eq!(p.dead_time_s, 0.1);
        assert!((p.Kv - 0.8 * base.Kv).abs() < 1e-15);
        assert_eq!(dead_time_factor(&[]), 1.0);
    }

    #[test]
    fn rejects_bad_entries_clearly() {
        assert!(parse("beta_e").unwrap_err().contains("KEY=FACTOR"));
        assert!(parse("J=abc").unwrap_err().contains("not a number"));
        assert!(parse("J=-1").unwrap_err().contains("> 0"));
        assert!(parse("J=2,J=3").unwrap_err().contains("twice"));
        let base = PlantParams::default();
        let e = apply(&base, &parse("beta=2").unwrap()).unwrap_err();
        assert!(e.contains("unknown [plant] key 'beta'"), "{e}");
        let e = apply(&base, &parse("valve_lag=2").unwrap()).unwrap_err();
        assert!(e.contains("not a number"), "{e}");
    }

    #[test]
    fn keys_the_simulated_plant_does_not_use_are_refused() {
        let base = PlantParams::default();
        let e = apply(&base, &parse("rated_current=2").unwrap()).unwrap_err();
        assert!(e.contains("does not use it"), "{e}");
        let e = apply(&base, &parse("tau_v=2").unwrap()).unwrap_err();
        assert!(e.contains("valve_lag"), "{e}");
        let lagged = PlantParams {
            valve_lag: true,
            ..base
        };
        assert!(apply(&lagged, &parse("tau_v=2").unwrap()).is_ok());
    }
}
