//! The results table of a sweep: `results.md` (the paper's columns, best value per column in
//! bold) and `results.csv` (raw values, one row per variant).

use crate::cmd_eval::VariantMetrics;

/// What became of one variant.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// Trained and evaluated (now or by an earlier run of the sweep).
    Done(VariantMetrics),
    /// Training or evaluation failed; the message says why.
    Failed(String),
}

/// One row of the results, in sweep order.
#[derive(Debug, Clone)]
pub struct Row {
    /// Variant name.
    pub name: String,
    /// Its metrics or its failure.
    pub outcome: Outcome,
}

/// Which way a column improves.
#[derive(Clone, Copy)]
enum Better {
    Higher,
    Lower,
}

/// The table's metric columns: header, value, decimals, scale, direction.
type Column = (&'static str, fn(&VariantMetrics) -> f64, usize, f64, Better);

const COLUMNS: [Column; 8] = [
    ("CLS-NR", |m| m.cls_nr, 2, 100.0, Better::Higher),
    ("S-CR", |m| m.s_cr, 2, 100.0, Better::Higher),
    ("S-Area", |m| m.s_area, 2, 100.0, Better::Higher),
    ("S-PR", |m| m.s_pr, 2, 100.0, Better::Higher),
    ("S-Comfort", |m| m.s_comfort, 2, 100.0, Better::Higher),
    ("selector loss", |m| m.selector_loss, 3, 1.0, Better::Lower),
    (
        "generator loss",
        |m| m.generator_loss,
        3,
        1.0,
        Better::Lower,
    ),
    ("ADE (m)", |m| m.ade, 3, 1.0, Better::Lower),
];

fn cell(v: f64, decimals: usize, scale: f64) -> Option<String> {
    v.is_finite().then(|| format!("{:.*}", decimals, v * scale))
}

/// Makes text safe inside one Markdown table cell.
fn md_cell(s: &str) -> String {
    s.replace('|', "/").replace(['\n', '\r'], " ")
}

/// `results.md`: a heading with the sweep's description, the table, and a note on the chart.
/// Closed-loop metrics are shown in percent as in the paper; the best value of each column is
/// bold when at least two variants finished.
pub fn markdown(description: &str, rows: &[Row]) -> String {
    let mut s = format!("# {}\n\n", md_cell(description.trim()));
    s.push_str(
        "Closed-loop metrics (non-reactive, CLS-NR and its sub-scores) in percent as in the paper; \
         selector loss, generator loss and ADE (of the mode selector's top mode) open loop on the \
         validation split (lower is better). Best value per column in **bold**.\n\n",
    );
    s.push_str("| # | variant |");
    for c in COLUMNS {
        s.push_str(&format!(" {} |", c.0));
    }
    s.push_str("\n|---|---|");
    for _ in COLUMNS {
        s.push_str("---|");
    }
    s.push('\n');
    let done: Vec<&VariantMetrics> = rows
        .iter()
        .filter_map(|r| match &r.outcome {
            Outcome::Done(m) => Some(m),
            Outcome::Failed(_) => None,
        })
        .collect();
    // Best cell text per column (compared after rounding, so ties in what is shown all win).
    let best: Vec<Option<String>> = COLUMNS
        .iter()
        .map(|&(_, f, d, sc, better)| {
            if done.len() < 2 {
                return None;
            }
            let vals = done.iter().map(|m| f(m)).filter(|v| v.is_finite());
            let b = match better {
                Better::Higher => vals.fold(f64::NEG_INFINITY, f64::max),
                Better::Lower => vals.fold(f64::INFINITY, f64::min),
            };
            cell(b, d, sc)
        })
        .collect();
    for (i, r) in rows.iter().enumerate() {
        s.push_str(&format!("| {} | {} |", i + 1, md_cell(&r.name)));
        match &r.outcome {
            Outcome::Done(m) => {
                for (c, b) in COLUMNS.iter().zip(&best) {
                    let text = cell((c.1)(m), c.2, c.3);
                    match text {
                        Some(t) if b.as_ref() == Some(&t) => s.push_str(&format!(" **{t}** |")),
                        Some(t) => s.push_str(&format!(" {t} |")),
                        None => s.push_str(" n/a |"),
                    }
                }
            }
            Outcome::Failed(msg) => {
                s.push_str(&format!(" failed: {} |", md_cell(msg)));
                for _ in 1..COLUMNS.len() {
                    s.push_str(" |");
                }
            }
        }
        s.push('\n');
    }
    s.push_str(
        "\nChart `results.png` (no text in the picture): three panels, top to bottom CLS-NR \
         (0 to 100), selector loss and generator loss (each from 0 to its largest value); one \
         bar per variant, left to right in the order of the `#` column. A failed variant has a \
         red mark instead of a bar.\n",
    );
    s
}

/// `results.csv`: one row per variant with the raw values (closed-loop scores as fractions
/// 0..1); failed variants have status `failed` and empty values.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "index,variant,status,cls_nr,s_cr,s_area,s_pr,s_comfort,selector_loss,generator_loss,ade,scenarios,samples\n",
    );
    for (i, r) in rows.iter().enumerate() {
        match &r.outcome {
            Outcome::Done(m) => s.push_str(&format!(
                "{},{},done,{},{},{},{},{},{},{},{},{},{}\n",
                i + 1,
                r.name,
                m.cls_nr,
                m.s_cr,
                m.s_area,
                m.s_pr,
                m.s_comfort,
                m.selector_loss,
                m.generator_loss,
                m.ade,
                m.scenarios,
                m.samples
            )),
            Outcome::Failed(_) => {
                s.push_str(&format!("{},{},failed,,,,,,,,,,\n", i + 1, r.name));
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(cls: f64, sel: f64, gen_loss: f64) -> VariantMetrics {
        VariantMetrics {
            cls_nr: cls,
            s_cr: 0.9922,
            s_area: 0.98455,
            s_pr: 0.5,
            s_comfort: 1.0,
            selector_loss: sel,
            generator_loss: gen_loss,
            ade: 1.25,
            scenarios: 8,
            samples: 32,
        }
    }

    #[test]
    fn markdown_matches_a_hand_written_table() {
        let rows = vec![
            Row {
                name: "il".into(),
                outcome: Outcome::Done(m(0.9082, 1.04, 147.5)),
            },
            Row {
                name: "rl".into(),
                outcome: Outcome::Done(m(0.9407, 1.0312, f64::NAN)),
            },
            Row {
                name: "bad".into(),
                outcome: Outcome::Failed("x | y\nz".into()),
            },
        ];
        let got = markdown("Table abla-rl | rows 1-2", &rows);
        // Written by hand. 0.98455 * 100 is the f64 nearest 98.455, which lies just below it,
        // so it shows as 98.45 (Python's format(0.98455 * 100, '.2f') agrees). Ties all bold;
        // the NaN generator loss shows as n/a and the other row's value wins.
        let expected = "\
# Table abla-rl / rows 1-2

Closed-loop metrics (non-reactive, CLS-NR and its sub-scores) in percent as in the paper; selector loss, generator loss and ADE (of the mode selector's top mode) open loop on the validation split (lower is better). Best value per column in **bold**.

| # | variant | CLS-NR | S-CR | S-Area | S-PR | S-Comfort | selector loss | generator loss | ADE (m) |
|---|---|---|---|---|---|---|---|---|---|
| 1 | il | 90.82 | **99.22** | **98.45** | **50.00** | **100.00** | 1.040 | **147.500** | **1.250** |
| 2 | rl | **94.07** | **99.22** | **98.45** | **50.00** | **100.00** | **1.031** | n/a | **1.250** |
| 3 | bad | failed: x / y z | | | | | | | |

Chart `results.png` (no text in the picture): three panels, top to bottom CLS-NR (0 to 100), selector loss and generator loss (each from 0 to its largest value); one bar per variant, left to right in the order of the `#` column. A failed variant has a red mark instead of a bar.
";
        assert_eq!(got, expected);
    }

    #[test]
    fn single_finished_variant_has_no_bold() {
        let rows = vec![Row {
            name: "only".into(),
            outcome: Outcome::Done(m(0.5, 1.0, 2.0)),
        }];
        let got = markdown("d", &rows);
        assert!(!got.contains("**5"), "{got}");
        assert!(
            got.contains(
                "| 1 | only | 50.00 | 99.22 | 98.45 | 50.00 | 100.00 | 1.000 | 2.000 | 1.250 |"
            ),
            "{got}"
        );
    }

    #[test]
    fn csv_matches_a_hand_written_table() {
        let rows = vec![
            Row {
                name: "il".into(),
                outcome: Outcome::Done(m(0.9082, 1.04, 147.5)),
            },
            Row {
                name: "x+y".into(),
                outcome: Outcome::Failed("boom".into()),
            },
        ];
        let expected = "\
index,variant,status,cls_nr,s_cr,s_area,s_pr,s_comfort,selector_loss,generator_loss,ade,scenarios,samples
1,il,done,0.9082,0.9922,0.98455,0.5,1,1.04,147.5,1.25,8,32
2,x+y,failed,,,,,,,,,,
";
        assert_eq!(csv(&rows), expected);
        // Every line has the header's number of fields.
        for l in csv(&rows).lines() {
            assert_eq!(l.split(',').count(), 13, "{l}");
        }
    }
}
