//! The sweep file: parsing (serde, unknown keys rejected) and the checks that need no other file.
//!
//! Override keys are not checked here: they are checked against the training config in
//! [`super::expand`], where the base config is known.

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

/// A sweep error: the file, and where known the variant and the key it concerns.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepError {
    /// The sweep file (or another origin) the error is in.
    pub origin: String,
    /// The variant concerned, if any.
    pub variant: Option<String>,
    /// The dotted key concerned, if any.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl SweepError {
    /// An error of the file as a whole.
    pub fn file(origin: &str, message: impl Into<String>) -> Self {
        Self {
            origin: origin.to_string(),
            variant: None,
            key: None,
            message: message.into(),
        }
    }

    /// An error of one variant (and optionally one of its keys).
    pub fn variant(
        origin: &str,
        variant: &str,
        key: Option<&str>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            origin: origin.to_string(),
            variant: Some(variant.to_string()),
            key: key.map(str::to_string),
            message: message.into(),
        }
    }
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sweep {}", self.origin)?;
        if let Some(v) = &self.variant {
            write!(f, ": variant `{v}`")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": key `{k}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SweepError {}

/// A YAML mapping kept in file order (serde maps sort or hash their keys); duplicate keys are
/// an error.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Ordered<V>(pub Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Ordered<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V2<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for V2<V> {
            type Value = Ordered<V>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a mapping of dotted keys")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
                let mut out: Vec<(String, V)> = vec![];
                while let Some((k, v)) = m.next_entry::<String, V>()? {
                    if out.iter().any(|(o, _)| *o == k) {
                        return Err(de::Error::custom(format!("duplicate key `{k}`")));
                    }
                    out.push((k, v));
                }
                Ok(Ordered(out))
            }
        }
        d.deserialize_map(V2(std::marker::PhantomData))
    }
}

/// Run-control overrides applied to every variant (for speed) and the `carp train` flags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    /// Sets `training.max_steps` of every variant (a variant's own `set` wins).
    pub max_steps: Option<u64>,
    /// Stage-1 (transition model) steps; 0 = the variant's `max_steps`.
    pub transition_steps: u64,
    /// Every n-th log of the cache is validation (training and open-loop evaluation).
    pub val_every: usize,
    /// Backend: cpu, wgpu or auto.
    pub device: String,
}

impl Default for TrainSection {
    fn default() -> Self {
        Self {
            max_steps: None,
            transition_steps: 0,
            val_every: 4,
            device: "cpu".into(),
        }
    }
}

/// How every variant is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    /// Closed-loop scenarios at most.
    pub max_scenarios: usize,
    /// Open-loop validation batches at most.
    pub max_batches: usize,
    /// Query the planner at 1 Hz in closed loop (faster) instead of 10 Hz.
    pub one_hz: bool,
}

impl Default for EvalSection {
    fn default() -> Self {
        Self {
            max_scenarios: 24,
            max_batches: 50,
            one_hz: false,
        }
    }
}

/// One named variant: dotted `TrainConfig` keys and their values.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    /// Variant name: the run folder `OUT/<name>` and the row label.
    pub name: String,
    /// Overrides, e.g. `ablation.knn: false`.
    #[serde(default)]
    pub set: Ordered<Value>,
}

/// A sweep file as written (see the module doc of [`crate::sweep`] for the schema).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Which paper table (and rows) the sweep reproduces.
    pub description: String,
    /// Base training config YAML.
    pub base: String,
    /// A built cache; its `index.arrow` and map packs seed rebuilt caches.
    pub cache: String,
    /// GeoPackage maps root for closed-loop evaluation (and recompiled map packs).
    pub maps: String,
    /// Output folder; default `out/sweeps/<file stem>`.
    #[serde(default)]
    pub out: Option<String>,
    /// Run control.
    #[serde(default)]
    pub train: TrainSection,
    /// Evaluation.
    #[serde(default)]
    pub eval: EvalSection,
    /// Named variants.
    #[serde(default)]
    pub variants: Vec<VariantSpec>,
    /// Cartesian product over keys (combined with every named variant).
    #[serde(default)]
    pub grid: Ordered<Vec<Value>>,
}

/// Folder names the sweep uses itself.
const RESERVED: &[&str] = &["caches"];

/// Is `name` usable as a variant (folder) name?
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && !RESERVED.contains(&name)
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '+'))
}

impl SweepSpec {
    /// Parses a sweep file and checks what needs no other file; `origin` names it in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self, SweepError> {
        let spec: SweepSpec =
            serde_saphyr::from_str(text).map_err(|e| SweepError::file(origin, e.to_string()))?;
        spec.check(origin)?;
        Ok(spec)
    }

    fn check(&self, origin: &str) -> Result<(), SweepError> {
        if self.description.trim().is_empty() {
            return Err(SweepError::file(
                origin,
                "`description` is empty: say which paper table the sweep reproduces",
            ));
        }
        if self.variants.is_empty() && self.grid.0.is_empty() {
            return Err(SweepError::file(
                origin,
                "no `variants` and no `grid`: nothing to run",
            ));
        }
        if self.train.val_every == 1 {
            return Err(SweepError::file(
                origin,
                "`train.val_every` 1 would hold out every log; use 0 (no split) or >= 2",
            ));
        }
        for (i, v) in self.variants.iter().enumerate() {
            if !valid_name(&v.name) {
                return Err(SweepError::file(
                    origin,
                    format!(
                        "variants[{i}]: name `{}` must be non-empty, use only A-Z a-z 0-9 . _ - +, not start with `.` and not be `caches`",
                        v.name
                    ),
                ));
            }
            if let Some(d) = self.variants[..i].iter().find(|o| o.name == v.name) {
                return Err(SweepError::file(
                    origin,
                    format!("variants[{i}]: duplicate name `{}`", d.name),
                ));
            }
        }
        for (k, vals) in &self.grid.0 {
            if vals.is_empty() {
                return Err(SweepError::file(
                    origin,
                    format!("grid key `{k}` has no values"),
                ));
            }
            if let Some(bad) = vals.iter().find(|v| v.is_array() || v.is_object()) {
                return Err(SweepError::file(
                    origin,
                    format!("grid key `{k}`: values must be scalars, got {bad}"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
description: "Table abla-rl"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 100, transition_steps: 50, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: il
    set: { training.stage: il }
  - name: rl-de
    set: { training.stage: rl, ablation.reward_collision: false, ablation.reward_drivable: false }
grid:
  ablation.mode_dropout: [true, false]
  ablation.horizon: [3, 8]
"#;

    #[test]
    fn parses_every_field_in_file_order() {
        let s = SweepSpec::from_yaml(GOOD, "g.yaml").unwrap();
        assert_eq!(s.description, "Table abla-rl");
        assert_eq!(s.base, "configs/train/small.yaml");
        assert_eq!(s.out, None);
        assert_eq!(
            s.train,
            TrainSection {
                max_steps: Some(100),
                transition_steps: 50,
                val_every: 4,
                device: "cpu".into()
            }
        );
        assert_eq!(
            s.eval,
            EvalSection {
                max_scenarios: 8,
                max_batches: 10,
                one_hz: true
            }
        );
        assert_eq!(s.variants.len(), 2);
        assert_eq!(s.variants[0].name, "il");
        assert_eq!(
            s.variants[0].set.0,
            vec![("training.stage".to_string(), Value::from("il"))]
        );
        // File order, not alphabetical order.
        let keys: Vec<&str> = s.variants[1]
            .set
            .0
            .iter()
            .map(|(k, _)| k.as_str())
            .collect();
        assert_eq!(
            keys,
            [
                "training.stage",
                "ablation.reward_collision",
                "ablation.reward_drivable"
            ]
        );
        assert_eq!(s.variants[1].set.0[1].1, Value::Bool(false));
        let gk: Vec<&str> = s.grid.0.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(gk, ["ablation.mode_dropout", "ablation.horizon"]);
        assert_eq!(s.grid.0[1].1, vec![Value::from(3), Value::from(8)]);
    }

    #[test]
    fn defaults_of_optional_sections() {
        let s = SweepSpec::from_yaml(
            "description: d\nbase: b\ncache: c\nmaps: m\ngrid: { ablation.knn: [true] }\n",
            "x",
        )
        .unwrap();
        assert_eq!(s.train, TrainSection::default());
        assert_eq!(s.eval, EvalSection::default());
        assert!(s.variants.is_empty());
    }

    #[test]
    fn unknown_top_level_and_section_keys_are_named() {
        let e = SweepSpec::from_yaml(&GOOD.replace("maps:", "mapz:"), "s.yaml").unwrap_err();
        assert!(e.message.contains("mapz"), "{e}");
        assert!(e.to_string().starts_with("sweep s.yaml"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("one_hz", "one_hertz"), "s.yaml").unwrap_err();
        assert!(e.message.contains("one_hertz"), "{e}");
        let e = SweepSpec::from_yaml(
            &GOOD.replace("set: { training.stage: il }", "sett: {}"),
            "s",
        )
        .unwrap_err();
        assert!(e.message.contains("sett"), "{e}");
    }

    #[test]
    fn missing_and_bad_fields() {
        let e = SweepSpec::from_yaml(&GOOD.replace("description: \"Table abla-rl\"", ""), "s")
            .unwrap_err();
        assert!(e.message.contains("description"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("\"Table abla-rl\"", "\" \""), "s").unwrap_err();
        assert!(e.message.contains("`description` is empty"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("name: il", "name: rl-de"), "s").unwrap_err();
        assert!(e.message.contains("duplicate name `rl-de`"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("name: il", "name: a/b"), "s").unwrap_err();
        assert!(e.message.contains("`a/b`"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("[3, 8]", "[]"), "s").unwrap_err();
        assert!(
            e.message.contains("`ablation.horizon` has no values"),
            "{e}"
        );
        let e = SweepSpec::from_yaml(&GOOD.replace("[3, 8]", "[[3]]"), "s").unwrap_err();
        assert!(e.message.contains("scalars"), "{e}");
        let e = SweepSpec::from_yaml(&GOOD.replace("max_steps: 100", "max_steps: lots"), "s")
            .unwrap_err();
        assert!(
            e.message.contains("lots") || e.message.contains("max_steps"),
            "{e}"
        );
        let e =
            SweepSpec::from_yaml("description: d\nbase: b\ncache: c\nmaps: m\n", "s").unwrap_err();
        assert!(e.message.contains("nothing to run"), "{e}");
        let dup = "description: d\nbase: b\ncache: c\nmaps: m\nvariants:\n  - name: a\n    set:\n      ablation.knn: true\n      ablation.knn: false\n";
        let e = SweepSpec::from_yaml(dup, "s").unwrap_err();
        assert!(e.message.contains("ablation.knn"), "{e}");
    }

    #[test]
    fn names() {
        assert!(valid_name("rl-de+mode_dropout-true.0"));
        for bad in ["", ".hidden", "caches", "a b", "a/b", "ü"] {
            assert!(!valid_name(bad), "{bad}");
        }
    }
}
