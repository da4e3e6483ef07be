//! The strategies' noise model as the user names it (`--nugget` on run and serve, `[kriging]
//! nugget` in a file; docs/cli.md): `dace`, a number, `jitter`, `fit` or `replicates`, and
//! what each becomes in the surrogate ([`SurrogateSettings::nugget`] and
//! [`SurrogateSettings::replicate_noise`]). Unset, the preset decides (the default preset's
//! small fitted jitter, or `replicates` for means of noisy replicates,
//! [`super::search::SearchSettings::with_replicate_noise`]; the paper's DACE nugget).

use crate::kriging::Nugget;
use crate::strategy::surrogate::SurrogateSettings;
use serde::{Deserialize, Deserializer};
use std::fmt;
use std::str::FromStr;

/// How the surrogate treats noise in the told values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NuggetMode {
    /// DACE's `(10+m)·eps` only: the model interpolates.
    Dace,
    /// A fixed nugget, in units of the normalised process variance (≥ 0).
    Value(f64),
    /// The default preset's: a small nugget (1e-6 of the process variance) that the likelihood
    /// refines with theta, without a scan (it only regularises the correlation matrix). Named
    /// so that a run with `--repeats` > 1, whose default is `replicates`, can choose it.
    Jitter,
    /// A nugget fitted with theta by the likelihood, scanned over [1e-10, 1] first (the noise
    /// may be anywhere in that range): one noise level for every point.
    Fit,
    /// Heteroscedastic: each value's measured variance (its replicates' variance over their
    /// count, or serve's `y_var`), normalised like y, on R's diagonal, with the fitted nugget
    /// of `fit` as its floor (Bouhlel et al. 2019; SMT's `use_het_noise`). A value without a
    /// measured variance gets the floor alone.
    Replicates,
}

impl NuggetMode {
    /// The name `config.toml` records: `dace`, `fit`, `replicates`, or the number.
    pub fn canonical(self) -> String {
        match self {
            NuggetMode::Dace => "dace".into(),
            NuggetMode::Value(v) => v.to_string(),
            NuggetMode::Jitter => "jitter".into(),
            NuggetMode::Fit => "fit".into(),
            NuggetMode::Replicates => "replicates".into(),
        }
    }

    /// `surrogate` with this noise model.
    pub fn apply(self, surrogate: SurrogateSettings) -> SurrogateSettings {
        let fitted = Nugget::Fitted {
            initial: 1e-6,
            lower: 1e-10,
            upper: 1.0,
            scan: true,
        };
        let (nugget, replicate_noise) = match self {
            NuggetMode::Dace => (Nugget::Dace, false),
            NuggetMode::Value(0.0) => (Nugget::Dace, false),
            NuggetMode::Value(value) => (Nugget::Fixed { value }, false),
            NuggetMode::Jitter => (SurrogateSettings::default().nugget, false),
            NuggetMode::Fit => (fitted, false),
            NuggetMode::Replicates => (fitted, true),
        };
        SurrogateSettings {
            nugget,
            replicate_noise,
            ..surrogate
        }
    }
}

impl fmt::Display for NuggetMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.canonical())
    }
}

impl FromStr for NuggetMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "dace" => Ok(NuggetMode::Dace),
            "fit" => Ok(NuggetMode::Fit),
            "jitter" => Ok(NuggetMode::Jitter),
            "replicates" => Ok(NuggetMode::Replicates),
            t => match t.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(NuggetMode::Value(v)),
                _ => Err(format!(
                    "unknown nugget '{s}', expected dace, a number >= 0, jitter, fit or replicates"
                )),
            },
        }
    }
}

/// serde: `[kriging] nugget` as a name (`"fit"`) or a number (`1e-6`).
pub fn opt_nugget<'de, D: Deserializer<'de>>(de: D) -> Result<Option<NuggetMode>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Number(f64),
        Name(String),
    }
    match Option::<Raw>::deserialize(de)? {
        None => Ok(None),
        Some(Raw::Number(v)) => NuggetMode::from_str(&v.to_string())
            .map(Some)
            .map_err(serde::de::Error::custom),
        Some(Raw::Name(s)) => NuggetMode::from_str(&s)
            .map(Some)
            .map_err(serde::de::Error::custom),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_numbers_parse_and_round_trip() {
        for m in [
            NuggetMode::Dace,
            NuggetMode::Fit,
            NuggetMode::Jitter,
            NuggetMode::Replicates,
            NuggetMode::Value(1e-6),
            NuggetMode::Value(0.25),
        ] {
            assert_eq!(m.canonical().parse::<NuggetMode>(), Ok(m));
        }
        assert_eq!(" FIT ".parse::<NuggetMode>(), Ok(NuggetMode::Fit));
        for bad in ["-1", "nan", "inf", "replicate", ""] {
            let e = bad.parse::<NuggetMode>().unwrap_err();
            assert!(
                e.contains("expected dace, a number >= 0, jitter, fit or replicates"),
                "{e}"
            );
        }
    }

    #[test]
    fn each_mode_sets_the_surrogate() {
        let base = SurrogateSettings::default();
        let s = NuggetMode::Replicates.apply(base.clone());
        assert!(s.replicate_noise);
        assert!(matches!(s.nugget, Nugget::Fitted { scan: true, .. }));
        let s = NuggetMode::Fit.apply(base.clone());
        assert!(!s.replicate_noise);
        assert!(matches!(s.nugget, Nugget::Fitted { scan: true, .. }));
        assert_eq!(NuggetMode::Dace.apply(base.clone()).nugget, Nugget::Dace);
        // The jitter is the default preset's model, whatever the surrogate had before.
        let paper = crate::strategy::candidate::CandidateSettings::paper().surrogate;
        let s = NuggetMode::Jitter.apply(paper);
        assert!(!s.replicate_noise);
        assert!(matches!(
            s.nugget,
            Nugget::Fitted {
                initial: 1e-6,
                scan: false,
                ..
            }
        ));
        assert_eq!(s.nugget, base.nugget);
        assert_eq!(
            NuggetMode::Value(0.0).apply(base.clone()).nugget,
            Nugget::Dace
        );
        assert_eq!(
            NuggetMode::Value(1e-4).apply(base).nugget,
            Nugget::Fixed { value: 1e-4 }
        );
    }
}
