//! Command-line specifications the processes and tools share, parsed once: per-joint gain overrides by joint-name
//! pattern (`PATTERN=KP/KD[,…]`) and fixed-length float lists (`x,y,yaw`).

/// Why a specification was refused; the message names the offending item.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    #[error("`{item}`: expected PATTERN=KP/KD (either gain may be empty)")]
    GainShape { item: String },
    #[error("`{item}`: `{value}` is not a finite, non-negative number")]
    GainValue { item: String, value: String },
    #[error("expected {expected} finite comma-separated numbers, got {text:?}")]
    Floats { expected: usize, text: String },
}

/// One gain override: the joints whose name contains `pattern` get `kp` and/or `kd` (None: keep the current one).
#[derive(Debug, Clone, PartialEq)]
pub struct GainOverride {
    pub pattern: String,
    pub kp: Option<f64>,
    pub kd: Option<f64>,
}

/// Parses `PATTERN=KP/KD[,PATTERN=KP/KD…]` (`waist=/15`: kd 15 for every joint whose name contains "waist").
/// Gains must be finite and ≥ 0; empty items are skipped, so an empty spec is an empty list.
pub fn parse_gain_overrides(spec: &str) -> Result<Vec<GainOverride>, SpecError> {
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let shape = || SpecError::GainShape { item: item.into() };
        let (pattern, gains) = item.split_once('=').ok_or_else(shape)?;
        let (kp, kd) = gains.split_once('/').ok_or_else(shape)?;
        let num = |s: &str| -> Result<Option<f64>, SpecError> {
            let s = s.trim();
            if s.is_empty() {
                return Ok(None);
            }
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(Some(v)),
                _ => Err(SpecError::GainValue {
                    item: item.into(),
                    value: s.into(),
                }),
            }
        };
        out.push(GainOverride {
            pattern: pattern.trim().to_string(),
            kp: num(kp)?,
            kd: num(kd)?,
        });
    }
    Ok(out)
}

/// Parses exactly `N` finite comma-separated numbers (a pose `x,y,yaw`, a goal `x,y,z,yaw`).
pub fn parse_floats<const N: usize>(text: &str) -> Result<[f64; N], SpecError> {
    let bad = || SpecError::Floats {
        expected: N,
        text: text.into(),
    };
    let mut out = [0.0; N];
    let mut n = 0;
    for part in text.split(',') {
        let v: f64 = part.trim().parse().map_err(|_| bad())?;
        if n == N || !v.is_finite() {
            return Err(bad());
        }
        out[n] = v;
        n += 1;
    }
    if n == N {
        Ok(out)
    } else {
        Err(bad())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_overrides_parse_with_either_gain_left_out_and_bad_items_are_named() {
        assert_eq!(
            parse_gain_overrides("waist=/15, shoulder=80/2").unwrap(),
            vec![
                GainOverride {
                    pattern: "waist".into(),
                    kp: None,
                    kd: Some(15.0)
                },
                GainOverride {
                    pattern: "shoulder".into(),
                    kp: Some(80.0),
                    kd: Some(2.0)
                },
            ]
        );
        assert_eq!(parse_gain_overrides(" ").unwrap(), vec![]);
        for bad in [
            "waist",
            "waist=15",
            "waist=a/1",
            "waist=-1/1",
            "waist=1/inf",
        ] {
            let e = parse_gain_overrides(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{bad:?}: {e}");
        }
    }

    #[test]
    fn float_lists_need_exactly_n_finite_numbers() {
        assert_eq!(parse_floats::<3>("1, -2.5,0").unwrap(), [1.0, -2.5, 0.0]);
        for bad in ["1,2", "1,2,3,4", "1,x,3", "1,2,NaN", ""] {
            assert!(parse_floats::<3>(bad).is_err(), "{bad:?} accepted");
        }
    }
}
