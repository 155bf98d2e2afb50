//! How accuracy falls with occlusion, and how the errors spread: per run,
//! its targets in bins of their visible fraction (0.1 wide) with the
//! ADD(-S) accuracy and the BOP'19 average recalls of each bin, and each
//! target's ADD(-S) / diameter for the error histograms.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::{ColumnKind, Table};
use crate::evaluation::CRITERIA;
use crate::run_dir::{RunDirectory, TargetOutcome};

/// Number of visible-fraction bins: `[0, 0.1)`, ..., `[0.9, 1]`.
pub const VISIBILITY_BINS: usize = 10;

/// The criteria tallied per bin (those of a run's `targets.csv` it has):
/// ADD(-S), and the BOP'19 average recalls of MSSD and MSPD (a target's
/// share of their thresholds; a run's VSD is not kept per target).
pub const VISIBILITY_CRITERIA: [&str; 3] = ["ad", "ar_mssd", "ar_mspd"];

/// One bin's targets and the sum of their values under each tallied criterion.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bin {
    /// Targets whose visible fraction falls in the bin.
    pub targets: u64,
    /// Sum of their values, per criterion of [`VisibilityBins::criteria`].
    pub sums: Vec<f64>,
}

impl Bin {
    /// The mean value (0 to 1) under criterion `k`, `None` for an empty bin.
    pub fn mean(&self, k: usize) -> Option<f64> {
        (self.targets > 0).then(|| self.sums[k] / self.targets as f64)
    }
}

/// A run's targets by visible fraction.
#[derive(Clone, Debug, PartialEq)]
pub struct VisibilityBins {
    /// The criteria tallied: those of `VISIBILITY_CRITERIA` the run has.
    pub criteria: Vec<&'static str>,
    /// Per object, `VISIBILITY_BINS` bins.
    pub per_object: BTreeMap<u32, Vec<Bin>>,
    /// Every target together.
    pub overall: Vec<Bin>,
    /// Targets without a recorded visible fraction (in no bin).
    pub unknown: u64,
}

/// The bin of a visible fraction (1.0 goes into the last).
pub fn bin_of(visib_fract: f64) -> usize {
    ((visib_fract * VISIBILITY_BINS as f64).floor() as usize).min(VISIBILITY_BINS - 1)
}

/// A bin's range as written: `0.3-0.4`.
pub fn bin_label(bin: usize) -> String {
    format!(
        "{:.1}-{:.1}",
        bin as f64 / VISIBILITY_BINS as f64,
        (bin + 1) as f64 / VISIBILITY_BINS as f64
    )
}

impl VisibilityBins {
    /// The bins of `run`; `None` when no target has a visible fraction (a
    /// dataset without them, or a run of an older posebench).
    pub fn of(run: &RunDirectory) -> Option<VisibilityBins> {
        let columns: Vec<(&'static str, usize)> = VISIBILITY_CRITERIA
            .iter()
            .filter_map(|name| {
                let at = CRITERIA.iter().position(|c| c.name() == *name)?;
                let has = run
                    .outcomes
                    .values()
                    .flatten()
                    .all(|o| o.values.get(at).copied().flatten().is_some());
                has.then_some((*name, at))
            })
            .collect();
        let empty = || {
            vec![
                Bin {
                    targets: 0,
                    sums: vec![0.0; columns.len()],
                };
                VISIBILITY_BINS
            ]
        };
        let mut overall = empty();
        let mut per_object = BTreeMap::new();
        let mut unknown = 0;
        let mut any = false;
        for (&id, outcomes) in &run.outcomes {
            let bins = per_object.entry(id).or_insert_with(empty);
            for o in outcomes {
                let Some(v) = o.visib_fract else {
                    unknown += 1;
                    continue;
                };
                any = true;
                let b = bin_of(v);
                for bins in [&mut *bins, &mut overall] {
                    bins[b].targets += 1;
                    for (k, &(_, at)) in columns.iter().enumerate() {
                        bins[b].sums[k] += o.values[at].unwrap_or(0.0);
                    }
                }
            }
        }
        any.then(|| VisibilityBins {
            criteria: columns.iter().map(|(n, _)| *n).collect(),
            per_object,
            overall,
            unknown,
        })
    }

    /// The position of criterion `name` among the tallied ones.
    pub fn criterion(&self, name: &str) -> Option<usize> {
        self.criteria.iter().position(|c| *c == name)
    }
}

/// Each target's ADD(-S) / diameter, per object, infinite for a target
/// without a matched estimate; empty when the run lacks the errors
/// (`auc_ad`) or the diameters.
pub fn add_s_fractions(run: &RunDirectory) -> BTreeMap<u32, Vec<f64>> {
    let Some(at) = CRITERIA.iter().position(|c| c.name() == "auc_ad") else {
        return BTreeMap::new();
    };
    let fraction = |id: u32, o: &TargetOutcome| -> Option<f64> {
        Some(o.values.get(at).copied().flatten()? / run.diameters.get(&id)?)
    };
    run.outcomes
        .iter()
        .map(|(&id, outcomes)| {
            outcomes
                .iter()
                .map(|o| fraction(id, o))
                .collect::<Option<Vec<f64>>>()
                .map(|v| (id, v))
        })
        .collect::<Option<BTreeMap<u32, Vec<f64>>>>()
        .unwrap_or_default()
}

/// The label of a tallied criterion.
pub fn criterion_label(name: &str) -> &'static str {
    match name {
        "ad" => "ADD(-S) accuracy",
        "ar_mssd" => "AR_MSSD",
        _ => "AR_MSPD",
    }
}

/// The runs of `table` that have visible fractions, with their bins.
pub fn runs_with_bins(table: &Table) -> Vec<(&str, &VisibilityBins)> {
    table
        .columns
        .iter()
        .filter_map(|c| match &c.kind {
            ColumnKind::Run {
                visibility: Some(v),
                ..
            } => Some((c.label.as_str(), &**v)),
            _ => None,
        })
        .collect()
}

/// The Markdown section: for each run, one row per object and one for all
/// objects, one column per bin, each cell the ADD(-S) accuracy (%) and the
/// bin's targets.
pub fn markdown_section(table: &Table) -> String {
    let runs = runs_with_bins(table);
    let mut out = String::new();
    if runs.is_empty() {
        return out;
    }
    let _ = writeln!(out, "\n## ADD(-S) accuracy against the visible fraction\n");
    let _ = writeln!(
        out,
        "Each cell: accuracy (%) of the targets whose visible fraction is in the bin, and their number; – for none.\n"
    );
    let heads: Vec<String> = (0..VISIBILITY_BINS).map(bin_label).collect();
    for (label, bins) in runs {
        let Some(k) = bins.criterion("ad") else {
            continue;
        };
        let _ = writeln!(out, "### {label}\n");
        let _ = writeln!(out, "| Object | {} |", heads.join(" | "));
        let _ = writeln!(out, "|:--|{}", "--:|".repeat(heads.len()));
        let cells = |row: &[Bin]| -> String {
            row.iter()
                .map(|b| {
                    b.mean(k).map_or_else(
                        || "–".to_string(),
                        |m| format!("{:.1} ({})", 100.0 * m, b.targets),
                    )
                })
                .collect::<Vec<_>>()
                .join(" | ")
        };
        for &id in &table.rows {
            if let Some(row) = bins.per_object.get(&id) {
                let _ = writeln!(out, "| {} | {} |", table.object_label(id), cells(row));
            }
        }
        let _ = writeln!(out, "| all | {} |", cells(&bins.overall));
        if bins.unknown > 0 {
            let _ = writeln!(
                out,
                "\n{} targets have no recorded visible fraction.",
                bins.unknown
            );
        }
        out.push('\n');
    }
    out
}

/// The CSV of every run's bins: `run,obj_id,bin_low,bin_high,targets`, then
/// the mean of each tallied criterion (`ad` as accuracy in %, the ARs from
/// 0 to 1; empty for an empty bin or a criterion the run lacks). `obj_id` is
/// `all` for every object together.
pub fn csv(table: &Table) -> String {
    let mut out = String::from("run,obj_id,bin_low,bin_high,targets");
    for name in VISIBILITY_CRITERIA {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    for (label, bins) in runs_with_bins(table) {
        let rows = bins
            .per_object
            .iter()
            .map(|(id, row)| (id.to_string(), row))
            .chain(std::iter::once(("all".to_string(), &bins.overall)));
        for (id, row) in rows {
            for (b, bin) in row.iter().enumerate() {
                let _ = write!(
                    out,
                    "{},{id},{:.1},{:.1},{}",
                    crate::output::csv_text_cell(label),
                    b as f64 / VISIBILITY_BINS as f64,
                    (b + 1) as f64 / VISIBILITY_BINS as f64,
                    bin.targets
                );
                for name in VISIBILITY_CRITERIA {
                    let value = bins
                        .criterion(name)
                        .and_then(|k| bin.mean(k))
                        .map(|m| if name == "ad" { 100.0 * m } else { m });
                    let _ = write!(
                        out,
                        ",{}",
                        value.map_or_else(String::new, |v| format!("{v:.4}"))
                    );
                }
                out.push('\n');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::parse_run;

    /// A run of five targets of object 1 from its `targets.csv`.
    fn parse(targets: &str) -> crate::error::Result<RunDirectory> {
        let summary = br#"{"protocol": "bop", "protocol_settings": {}, "dataset": {"kind": "lm", "scenes": [1]},
            "per_object_targets": {"1": 5}, "per_object_missed": {"1": 0}, "ad_curve": {},
            "models": {"1": {"diameter_mm": 100.0}}}"#;
        parse_run("r", std::path::Path::new("r"), summary, targets.as_bytes())
    }

    fn run(targets: &str) -> RunDirectory {
        parse(targets).unwrap()
    }

    const TARGETS: &str = "scene_id,im_id,obj_id,gt_id,visib_fract,ad,add,adi,proj,rete,ar_mssd,ar_mspd,auc_adi,auc_ad
1,0,1,0,0.05,0,0,0,0,0,0.0,0.2,inf,inf
1,1,1,0,0.95,1,1,1,1,1,1.0,0.8,3.0,4.0
1,2,1,0,1.0,0,0,0,0,0,0.5,0.4,30.0,30.0
1,3,1,0,0.1,1,1,1,1,1,0.9,1.0,5.0,9.0
1,4,1,0,,1,1,1,1,1,0.9,1.0,5.0,9.5
";

    #[test]
    fn targets_fall_into_bins_of_their_visible_fraction() {
        assert_eq!(
            (
                bin_of(0.0),
                bin_of(0.0999),
                bin_of(0.1),
                bin_of(0.95),
                bin_of(1.0)
            ),
            (0, 0, 1, 9, 9)
        );
        let bins = VisibilityBins::of(&run(TARGETS)).unwrap();
        assert_eq!(bins.criteria, ["ad", "ar_mssd", "ar_mspd"]);
        assert_eq!(bins.unknown, 1);
        let row = &bins.per_object[&1];
        assert_eq!(row, &bins.overall);
        let counts: Vec<u64> = row.iter().map(|b| b.targets).collect();
        assert_eq!(counts, [1, 1, 0, 0, 0, 0, 0, 0, 0, 2]);
        // The last bin holds 0.95 (right) and 1.0 (wrong).
        assert_eq!(row[9].mean(0), Some(0.5));
        assert_eq!(row[9].mean(1), Some(0.75));
        assert_eq!(row[2].mean(0), None);
        let csv = {
            let table = crate::compare::ablation(
                &[run(TARGETS)],
                &crate::compare::CompareSettings {
                    metric: Some(crate::compare::Metric::add_or_adds()),
                    resamples: 10,
                    seed: 0,
                    allow_mixed: false,
                    strict_protocol: false,
                },
            )
            .unwrap();
            csv(&table[0])
        };
        assert!(
            csv.contains("\nr,1,0.9,1.0,2,50.0000,0.7500,0.6000\n"),
            "{csv}"
        );
        assert!(csv.contains("\nr,all,0.2,0.3,0,,,\n"), "{csv}");
        assert_eq!(csv.lines().count(), 1 + 2 * VISIBILITY_BINS);
    }

    #[test]
    fn fractions_of_the_diameter_and_runs_without_visible_fractions() {
        let r = run(TARGETS);
        assert_eq!(
            add_s_fractions(&r)[&1],
            [f64::INFINITY, 0.04, 0.3, 0.09, 0.095]
        );
        // A run of an older posebench: no visib_fract column.
        let old: String = TARGETS
            .lines()
            .map(|l| {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells.remove(4);
                cells.join(",") + "\n"
            })
            .collect();
        assert!(VisibilityBins::of(&run(&old)).is_none());
        let e = parse(&TARGETS.replace(",0.95,", ",1.5,"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3: visib_fract '1.5' is not a fraction from 0 to 1"),
            "{e}"
        );
    }
}
