//! Variants × grid → resolved, validated training configs, and the hash that says whether a
//! finished variant is still current.
//!
//! Overrides are applied to the base config serialised as JSON (every key present), so a key the
//! serialisation lacks is unknown; the result is parsed back with `deny_unknown_fields` and
//! checked with [`TrainConfig::validate`].

use carp_train::TrainConfig;
use serde_json::Value;

use super::spec::{EvalSection, SweepError, SweepSpec, TrainSection};

/// One variant ready to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedVariant {
    /// Folder name and row label.
    pub name: String,
    /// Every override applied, in order (sweep `train.max_steps` first, then `set`, then grid).
    pub overrides: Overrides,
    /// The resolved, validated config.
    pub config: TrainConfig,
}

/// Sets dotted `key` of `root` to `val`; the key must already exist and name a value, not a
/// section. The error says which part of the key is unknown and what is known there.
pub fn apply_override(root: &mut Value, key: &str, val: &Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("malformed dotted key".into());
    }
    let mut cur = root;
    for (i, p) in parts.iter().enumerate() {
        let prefix = parts[..i].join(".");
        let Value::Object(map) = cur else {
            return Err(format!("`{prefix}` is a value, not a section"));
        };
        if !map.contains_key(*p) {
            let known: Vec<&str> = map.keys().map(String::as_str).collect();
            let place = if prefix.is_empty() {
                "the training config".to_string()
            } else {
                format!("`{prefix}`")
            };
            return Err(format!(
                "unknown key: {place} has no `{p}` (known: {})",
                known.join(", ")
            ));
        }
        cur = map.get_mut(*p).expect("checked above");
    }
    if cur.is_object() {
        return Err(format!(
            "`{key}` is a section; set its fields with dotted keys (e.g. `{key}.<field>`)"
        ));
    }
    *cur = val.clone();
    Ok(())
}

/// Applies `overrides` to `base` in order; the error names the first key that fails, either
/// unknown or of the wrong type (each step is parsed back into a [`TrainConfig`]).
pub fn resolve(
    base: &TrainConfig,
    overrides: &[(String, Value)],
) -> Result<TrainConfig, (Option<String>, String)> {
    let mut v = serde_json::to_value(base).map_err(|e| (None, e.to_string()))?;
    for (k, val) in overrides {
        apply_override(&mut v, k, val).map_err(|m| (Some(k.clone()), m))?;
        serde_json::from_value::<TrainConfig>(v.clone())
            .map_err(|e| (Some(k.clone()), format!("bad value {val}: {e}")))?;
    }
    let cfg: TrainConfig = serde_json::from_value(v).map_err(|e| (None, e.to_string()))?;
    cfg.validate().map_err(|m| (None, m))?;
    Ok(cfg)
}

/// Name part of one grid value: the key's last segment (the full key when two grid keys share
/// it) and the value, e.g. `mode_dropout-true`, with any character outside `A-Za-z0-9._-` as `_`.
fn grid_part(key: &str, leaf_unique: bool, val: &Value) -> String {
    let k = if leaf_unique {
        key.rsplit('.').next().unwrap_or(key)
    } else {
        key
    };
    let v = match val {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    format!("{k}-{v}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Dotted keys and their values, in order.
pub type Overrides = Vec<(String, Value)>;

/// Grid points in odometer order (first key slowest, last key fastest), each as its name and
/// its overrides; one empty point when there is no grid.
pub fn grid_points(grid: &[(String, Vec<Value>)]) -> Vec<(String, Overrides)> {
    let leaf = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let unique: Vec<bool> = grid
        .iter()
        .map(|(k, _)| grid.iter().filter(|(o, _)| leaf(o) == leaf(k)).count() == 1)
        .collect();
    let mut points: Vec<(Vec<String>, Overrides)> = vec![(vec![], vec![])];
    for (gi, (k, vals)) in grid.iter().enumerate() {
        let mut next = Vec::with_capacity(points.len() * vals.len());
        for (names, sets) in &points {
            for v in vals {
                let mut n = names.clone();
                n.push(grid_part(k, unique[gi], v));
                let mut s = sets.clone();
                s.push((k.clone(), v.clone()));
                next.push((n, s));
            }
        }
        points = next;
    }
    points.into_iter().map(|(n, s)| (n.join("+"), s)).collect()
}

/// Every variant of the sweep: each named variant (or the base alone when there are none)
/// combined with every grid point, named `<variant>+<grid point>`; errors name the variant
/// and the key.
pub fn expand(
    spec: &SweepSpec,
    base: &TrainConfig,
    origin: &str,
) -> Result<Vec<ResolvedVariant>, SweepError> {
    let mut common: Vec<(String, Value)> = vec![];
    if let Some(n) = spec.train.max_steps {
        common.push(("training.max_steps".into(), Value::from(n)));
    }
    let named: Vec<(String, Overrides)> = if spec.variants.is_empty() {
        vec![(String::new(), vec![])]
    } else {
        spec.variants
            .iter()
            .map(|v| (v.name.clone(), v.set.0.clone()))
            .collect()
    };
    let points = grid_points(&spec.grid.0);
    let mut out: Vec<ResolvedVariant> = vec![];
    for (vname, sets) in &named {
        for (gname, gsets) in &points {
            let name = match (vname.is_empty(), gname.is_empty()) {
                (true, _) => gname.clone(),
                (false, true) => vname.clone(),
                (false, false) => format!("{vname}+{gname}"),
            };
            let mut overrides = common.clone();
            overrides.extend(sets.iter().cloned());
            overrides.extend(gsets.iter().cloned());
            let config = resolve(base, &overrides)
                .map_err(|(key, m)| SweepError::variant(origin, &name, key.as_deref(), m))?;
            if out.iter().any(|o| o.name == name) {
                return Err(SweepError::variant(
                    origin,
                    &name,
                    None,
                    "duplicate variant name",
                ));
            }
            out.push(ResolvedVariant {
                name,
                overrides,
                config,
            });
        }
    }
    Ok(out)
}

/// What a variant's numbers depend on: the full resolved config (run-control keys included)
/// plus the sweep's run and evaluation settings. blake3 of the canonical JSON, hex.
pub fn variant_hash(cfg: &TrainConfig, train: &TrainSection, eval: &EvalSection) -> String {
    let v = serde_json::json!({
        "config": cfg,
        "transition_steps": train.transition_steps,
        "val_every": train.val_every,
        "eval": eval,
    });
    let text = serde_json::to_string(&v).unwrap_or_default();
    blake3::hash(text.as_bytes()).to_hex().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use carp_train::config::{ModeType, Stage};

    fn spec(body: &str) -> SweepSpec {
        let text = format!("description: t\nbase: b\ncache: c\nmaps: m\n{body}");
        SweepSpec::from_yaml(&text, "t.yaml").unwrap()
    }

    #[test]
    fn named_variants_apply_their_overrides_in_order() {
        let s = spec(
            "train: { max_steps: 7 }\nvariants:\n  - name: il\n    set: { training.stage: il, ablation.mode_type: lon }\n  - name: rl\n    set: { training.max_steps: 9 }\n",
        );
        let base = TrainConfig::default();
        let v = expand(&s, &base, "t.yaml").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].name, "il");
        assert_eq!(v[0].config.training.stage, Stage::Il);
        assert_eq!(v[0].config.ablation.mode_type, ModeType::Lon);
        assert_eq!(v[0].config.training.max_steps, 7);
        // Everything else is the base.
        let mut expect = base.clone();
        expect.training.stage = Stage::Il;
        expect.ablation.mode_type = ModeType::Lon;
        expect.training.max_steps = 7;
        assert_eq!(v[0].config, expect);
        // A variant's own key wins over the sweep's `train.max_steps`.
        assert_eq!(v[1].config.training.max_steps, 9);
        assert_eq!(v[1].config.training.stage, Stage::Rl);
    }

    #[test]
    fn grid_names_count_and_order() {
        let s =
            spec("grid:\n  ablation.mode_dropout: [true, false]\n  ablation.horizon: [1, 3, 8]\n");
        let v = expand(&s, &TrainConfig::default(), "t").unwrap();
        let names: Vec<&str> = v.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "mode_dropout-true+horizon-1",
                "mode_dropout-true+horizon-3",
                "mode_dropout-true+horizon-8",
                "mode_dropout-false+horizon-1",
                "mode_dropout-false+horizon-3",
                "mode_dropout-false+horizon-8",
            ]
        );
        let got: Vec<(bool, usize)> = v
            .iter()
            .map(|r| (r.config.ablation.mode_dropout, r.config.ablation.horizon))
            .collect();
        assert_eq!(
            got,
            [
                (true, 1),
                (true, 3),
                (true, 8),
                (false, 1),
                (false, 3),
                (false, 8)
            ]
        );
    }

    #[test]
    fn variants_times_grid_and_shared_leaf_names() {
        let s = spec(
            "variants:\n  - name: il\n    set: { training.stage: il }\n  - name: rl\ngrid:\n  training.seed: [1, 2]\n  ppo.clip: [0.1]\n  model.dropout: [0.0]\n  ablation.mode_type: [lon_lat]\n",
        );
        let v = expand(&s, &TrainConfig::default(), "t").unwrap();
        assert_eq!(v.len(), 2 * 2);
        assert_eq!(
            v[0].name,
            "il+seed-1+clip-0.1+dropout-0.0+mode_type-lon_lat"
        );
        assert_eq!(
            v[3].name,
            "rl+seed-2+clip-0.1+dropout-0.0+mode_type-lon_lat"
        );
        assert_eq!(v[3].config.training.seed, 2);
        assert_eq!(v[3].config.ppo.clip, 0.1);
        // Two keys ending in the same field keep their full key in the name; strings are
        // written bare and odd characters become `_`.
        let g = vec![
            ("a.x".to_string(), vec![Value::from(1)]),
            (
                "b.x".to_string(),
                vec![Value::from("p q"), Value::from(true)],
            ),
            ("c.y".to_string(), vec![Value::from(0.5)]),
        ];
        let names: Vec<String> = grid_points(&g).into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["a.x-1+b.x-p_q+y-0.5", "a.x-1+b.x-true+y-0.5"]);
        assert_eq!(grid_points(&[]), vec![(String::new(), vec![])]);
    }

    #[test]
    fn unknown_override_keys_name_variant_and_key() {
        let s = spec("variants:\n  - name: typo\n    set: { ablation.knnn: false }\n");
        let e = expand(&s, &TrainConfig::default(), "t.yaml").unwrap_err();
        assert_eq!(e.variant.as_deref(), Some("typo"));
        assert_eq!(e.key.as_deref(), Some("ablation.knnn"));
        assert!(e.message.contains("`ablation` has no `knnn`"), "{e}");
        assert!(e.message.contains("knn"), "{e}");
        let s = spec("variants:\n  - name: sec\n    set: { ablaton.knn: false }\n");
        let e = expand(&s, &TrainConfig::default(), "t.yaml").unwrap_err();
        assert!(
            e.message.contains("training config has no `ablaton`"),
            "{e}"
        );
        let s = spec("variants:\n  - name: deep\n    set: { ablation.knn.x: 1 }\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert!(e.message.contains("`ablation.knn` is a value"), "{e}");
        let s = spec("variants:\n  - name: whole\n    set: { ablation: {} }\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert!(e.message.contains("is a section"), "{e}");
        let s = spec("grid:\n  features.num_agentz: [4]\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert_eq!(e.variant.as_deref(), Some("num_agentz-4"));
        assert_eq!(e.key.as_deref(), Some("features.num_agentz"));
        let shown = e.to_string();
        assert!(
            shown.starts_with(
                "sweep t: variant `num_agentz-4`: key `features.num_agentz`: unknown key"
            ),
            "{shown}"
        );
    }

    #[test]
    fn bad_values_name_variant_and_key() {
        // Wrong type: caught when the override is parsed back.
        let s = spec("variants:\n  - name: t1\n    set: { training.stage: rlx }\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("training.stage"));
        assert!(e.message.contains("rlx"), "{e}");
        let s = spec("variants:\n  - name: t2\n    set: { ablation.horizon: 2.5 }\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert_eq!(
            (e.variant.as_deref(), e.key.as_deref()),
            (Some("t2"), Some("ablation.horizon"))
        );
        // Out of range: TrainConfig::validate names the key in its message.
        let s = spec("variants:\n  - name: far\n    set: { ablation.horizon: 9 }\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert_eq!(e.variant.as_deref(), Some("far"));
        assert!(e.message.contains("ablation.horizon"), "{e}");
        let s = spec("grid:\n  model.heads: [3]\n");
        let e = expand(&s, &TrainConfig::default(), "t").unwrap_err();
        assert_eq!(e.variant.as_deref(), Some("heads-3"));
        assert!(e.message.contains("model.d_model"), "{e}");
    }

    #[test]
    fn hash_follows_what_the_numbers_depend_on() {
        let c = TrainConfig::default();
        let (t, e) = (TrainSection::default(), EvalSection::default());
        let h = variant_hash(&c, &t, &e);
        assert_eq!(h.len(), 64);
        assert_eq!(h, variant_hash(&c.clone(), &t, &e));
        let mut c2 = c.clone();
        c2.training.max_steps = 5; // ignored by TrainConfig::hash_hex, not here
        assert_eq!(c2.hash_hex(), c.hash_hex());
        assert_ne!(variant_hash(&c2, &t, &e), h);
        let mut e2 = e.clone();
        e2.one_hz = true;
        assert_ne!(variant_hash(&c, &t, &e2), h);
        let t2 = TrainSection {
            transition_steps: 3,
            ..t.clone()
        };
        assert_ne!(variant_hash(&c, &t2, &e), h);
        // The device does not change the numbers' meaning.
        let t3 = TrainSection {
            device: "wgpu".into(),
            ..t
        };
        assert_eq!(variant_hash(&c, &t3, &e), h);
    }
}
