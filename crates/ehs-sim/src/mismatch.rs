//! `--mismatch KEY=FACTOR,...`: scale `[plant]` keys of the simulated plant only.

use ehs_model::PlantParams;

/// One `KEY=FACTOR` pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Factor {
    /// A numeric `[plant]` key, e.g. `beta_e`.
    pub key: String,
    /// The multiplier.
    pub factor: f64,
}

/// Parses `beta_e=0.7,J=1.2`; the keys are checked when applied.
pub fn parse(spec: &str) -> Result<Vec<Factor>, String> {
    spec.split(',')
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
        .collect()
}

/// Returns `params` with each factor's key multiplied; rejects unknown or non-numeric
/// keys and results that fail validation.
pub fn apply(params: &PlantParams, factors: &[Factor]) -> Result<PlantParams, String> {
    let mut table = toml::Table::try_from(params).map_err(|e| e.to_string())?;
    for f in factors {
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
    fn rejects_bad_entries_clearly() {
        assert!(parse("beta_e").unwrap_err().contains("KEY=FACTOR"));
        assert!(parse("J=abc").unwrap_err().contains("not a number"));
        assert!(parse("J=-1").unwrap_err().contains("> 0"));
        let base = PlantParams::default();
        let e = apply(&base, &parse("beta=2").unwrap()).unwrap_err();
        assert!(e.contains("unknown [plant] key 'beta'"), "{e}");
        let e = apply(&base, &parse("valve_lag=2").unwrap()).unwrap_err();
        assert!(e.contains("not a number"), "{e}");
    }
}
