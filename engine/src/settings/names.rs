//! Choices that users name in flags and files, as enums: the strategy, the candidate-point
//! preset, and (through [`Named`]) every other named choice of the library (correlation,
//! regression, design, output transform). Each has one canonical name, written in
//! `config.toml`, and may accept aliases when read.
//!
//! With the `clap` feature, each also implements `clap::ValueEnum` (listing the canonical names
//! in `--help` and accepting the aliases), so the command line and the files accept exactly the
//! same words.

use crate::design::Design;
use crate::kriging::{Correlation, Optimizer, Regression};
use crate::strategy::surrogate::YTransform;
use serde::{Deserialize, Deserializer};
use std::fmt;
use std::str::FromStr;

/// An enum with a canonical name per variant, parsed from its names and aliases.
pub trait Named: Copy + 'static {
    /// Every variant, in the order `--help` lists them.
    const ALL: &'static [Self];
    /// What the choice is, for messages ("strategy", "correlation").
    const WHAT: &'static str;
    /// The canonical name.
    fn canonical(self) -> &'static str;
    /// Other accepted spellings.
    fn aliases(self) -> &'static [&'static str] {
        &[]
    }
    /// Parses a canonical name or an alias (case-insensitive), or says what was expected.
    fn parse_name(s: &str) -> Result<Self, String> {
        let key = s.trim().to_ascii_lowercase();
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.canonical() == key || v.aliases().contains(&key.as_str()))
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|v| v.canonical()).collect();
                format!(
                    "unknown {} '{s}', expected one of {}",
                    Self::WHAT,
                    names.join(", ")
                )
            })
    }
}

/// Which strategy proposes points after the initial design.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StrategyKind {
    /// The candidate-point method (docs/design.md), the default.
    Candidate,
    /// Expected improvement on the kriging model.
    Ei,
    /// Lower confidence bound `μ − 2σ` on the kriging model.
    Lcb,
    /// The paper's genetic-algorithm baseline.
    Ga,
    /// Uniform random search.
    Random,
    /// Expected improvement and candidate steps in turn (the default with several
    /// objectives).
    EiCandidate,
}

impl Named for StrategyKind {
    const ALL: &'static [Self] = &[
        StrategyKind::Candidate,
        StrategyKind::Ei,
        StrategyKind::Lcb,
        StrategyKind::Ga,
        StrategyKind::Random,
        StrategyKind::EiCandidate,
    ];
    const WHAT: &'static str = "strategy";
    fn canonical(self) -> &'static str {
        match self {
            StrategyKind::Candidate => "candidate",
            StrategyKind::Ei => "ei",
            StrategyKind::Lcb => "lcb",
            StrategyKind::Ga => "ga",
            StrategyKind::Random => "random",
            StrategyKind::EiCandidate => "ei-candidate",
        }
    }
}

/// A named set of candidate-point settings (docs/design.md, "Candidate-point strategy").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Preset {
    /// The measured defaults of this project.
    #[default]
    Default,
    /// Regis & Shoemaker's (2007) candidate-point method with a perturbed and a uniform group of
    /// candidates, as Pan & Das ran it: 500·d + 500·d candidates, three step sizes, DACE's
    /// nugget, one correlation family, theta searched at every step. Alias `paper`.
    RegisShoemaker,
}

impl Named for Preset {
    const ALL: &'static [Self] = &[Preset::Default, Preset::RegisShoemaker];
    const WHAT: &'static str = "preset";
    fn canonical(self) -> &'static str {
        match self {
            Preset::Default => "default",
            Preset::RegisShoemaker => "regis-shoemaker",
        }
    }
    fn aliases(self) -> &'static [&'static str] {
        match self {
            Preset::Default => &[],
            Preset::RegisShoemaker => &["paper"],
        }
    }
}

impl Named for Correlation {
    const ALL: &'static [Self] = &Correlation::ALL;
    const WHAT: &'static str = "correlation";
    fn canonical(self) -> &'static str {
        self.name()
    }
    fn aliases(self) -> &'static [&'static str] {
        match self {
            Correlation::Exp => &["exponential", "correxp"],
            Correlation::ExpG => &["correxpg"],
            Correlation::Gauss => &["gaussian", "corrgauss"],
            Correlation::Lin => &["linear", "corrlin"],
            Correlation::Spherical => &["corrspherical"],
            Correlation::Cubic => &["corrcubic"],
            Correlation::Spline => &["corrspline"],
            Correlation::Matern32 | Correlation::Matern52 => &[],
        }
    }
}

impl Named for Regression {
    const ALL: &'static [Self] = &[
        Regression::Constant,
        Regression::Linear,
        Regression::Quadratic,
    ];
    const WHAT: &'static str = "regression";
    fn canonical(self) -> &'static str {
        self.name()
    }
    fn aliases(self) -> &'static [&'static str] {
        match self {
            Regression::Constant => &["0", "poly0", "regpoly0"],
            Regression::Linear => &["1", "poly1", "regpoly1"],
            Regression::Quadratic => &["2", "poly2", "regpoly2"],
        }
    }
}

impl Named for Design {
    const ALL: &'static [Self] = &[Design::Slhd, Design::Lhs];
    const WHAT: &'static str = "design";
    fn canonical(self) -> &'static str {
        self.name()
    }
}

impl Named for Optimizer {
    const ALL: &'static [Self] = &[Optimizer::Boxmin, Optimizer::Bfgs];
    const WHAT: &'static str = "optimizer";
    fn canonical(self) -> &'static str {
        self.name()
    }
}

impl Named for YTransform {
    const ALL: &'static [Self] = &[YTransform::None, YTransform::MedianCap, YTransform::Log];
    const WHAT: &'static str = "y transform";
    fn canonical(self) -> &'static str {
        self.name()
    }
}

/// `Display` and `FromStr` through [`Named`], for the enums defined here.
macro_rules! display_and_parse {
    ($($t:ty),*) => {$(
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.canonical())
            }
        }
        impl FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                <$t as Named>::parse_name(s)
            }
        }
    )*};
}
display_and_parse!(StrategyKind, Preset);

/// `clap::ValueEnum` through [`Named`]: `--help` lists the canonical names, parsing accepts
/// the aliases too.
#[cfg(feature = "clap")]
macro_rules! value_enum {
    ($($t:ty),*) => {$(
        impl clap::ValueEnum for $t {
            fn value_variants<'a>() -> &'a [Self] {
                <$t as Named>::ALL
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(self.canonical()).aliases(self.aliases().iter().copied()))
            }
        }
    )*};
}
#[cfg(feature = "clap")]
value_enum!(
    StrategyKind,
    Preset,
    Correlation,
    Regression,
    Design,
    YTransform
);

/// serde: an optional choice written by name (`correlation = "gauss"`), parsed with the same
/// names and aliases as the flags, the message listing the expected names.
pub fn opt_named<'de, D, T>(de: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Named,
{
    let text: Option<String> = Option::deserialize(de)?;
    text.map(|s| T::parse_name(&s).map_err(serde::de::Error::custom))
        .transpose()
}

/// serde: an optional list of choices written by name.
pub fn opt_named_list<'de, D, T>(de: D) -> Result<Option<Vec<T>>, D::Error>
where
    D: Deserializer<'de>,
    T: Named,
{
    let list: Option<Vec<String>> = Option::deserialize(de)?;
    list.map(|l| {
        l.iter()
            .map(|s| T::parse_name(s).map_err(serde::de::Error::custom))
            .collect()
    })
    .transpose()
}

/// serde: a choice written by its canonical name (`config.toml`).
pub fn named<S: serde::Serializer, T: Named>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v.canonical())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every canonical name and alias parses back to its variant, and the names of different
    /// variants never collide (a collision would make one variant unreachable).
    fn round_trip<T: Named + PartialEq + fmt::Debug>() {
        let mut seen = std::collections::HashSet::new();
        for &v in T::ALL {
            assert_eq!(T::parse_name(v.canonical()), Ok(v));
            assert_eq!(T::parse_name(&v.canonical().to_ascii_uppercase()), Ok(v));
            assert!(seen.insert(v.canonical()), "{} twice", v.canonical());
            for a in v.aliases() {
                assert_eq!(T::parse_name(a), Ok(v), "alias {a}");
                assert!(seen.insert(a), "{a} twice");
            }
        }
        let e = T::parse_name("nonsense").unwrap_err();
        assert!(
            e.contains("nonsense") && e.contains(T::ALL[0].canonical()),
            "{e}"
        );
    }

    #[test]
    fn names_round_trip_and_never_collide() {
        round_trip::<StrategyKind>();
        round_trip::<Preset>();
        round_trip::<Correlation>();
        round_trip::<Regression>();
        round_trip::<Design>();
        round_trip::<YTransform>();
        round_trip::<Optimizer>();
    }

    /// The aliases agree with the enums' own parsers (the kriging module's `FromStr`), so a
    /// name accepted by `krigopt fit` is accepted by `run` and the files.
    #[test]
    fn aliases_agree_with_the_kriging_parsers() {
        for &c in <Correlation as Named>::ALL {
            for a in c.aliases() {
                assert_eq!(a.parse::<Correlation>(), Ok(c), "{a}");
            }
        }
        for &r in <Regression as Named>::ALL {
            for a in r.aliases() {
                assert_eq!(a.parse::<Regression>(), Ok(r), "{a}");
            }
        }
        assert_eq!("paper".parse::<Preset>(), Ok(Preset::RegisShoemaker));
    }
}
