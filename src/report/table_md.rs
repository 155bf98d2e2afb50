//! `table.md`: the per-object ADD(-S) table, formatted like the paper's
//! tables (accuracy in %, one decimal; symmetric objects marked).

use std::fmt::Write;

use super::{RunContext, RunReport};
use crate::error::Result;
use crate::evaluation::Criterion;
use crate::evaluation::criteria::ADD_OR_ADDS;

/// The per-object ADD(-S) table.
pub struct TableMarkdown;

impl RunReport for TableMarkdown {
    fn file_name(&self) -> &'static str {
        "table.md"
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let ev = run.evaluation;
        let symmetric: Vec<String> = ev
            .settings
            .symmetric_object_ids
            .iter()
            .map(u32::to_string)
            .collect();
        let mut out = String::new();
        let _ = writeln!(
            out,
            "# ADD(-S) accuracy (%) on {} ({}), protocol {}\n",
            run.dataset.kind.name(),
            run.dataset.format,
            ev.settings.protocol.name()
        );
        let misses = ev.settings.misses.describe();
        let _ = writeln!(
            out,
            "Estimates: `{}`. Correct when ADD(-S) < 0.1 x diameter; ADD-S for the objects marked * \
             (symmetric ids: {}). {}{}. Targets: the {}.\n",
            run.backend,
            symmetric.join(", "),
            misses[..1].to_uppercase(),
            &misses[1..],
            ev.settings.targets.describe()
        );
        if let Some(p) = &run.dataset.provenance {
            let _ = writeln!(
                out,
                "Dataset made or changed by posebench (`{}`); depth: {}.\n",
                p.generator, p.depth
            );
        }
        out.push_str(&per_object_table(run));
        Ok(out.into_bytes())
    }
}

/// The per-object ADD(-S) table of `table.md` alone (without its heading
/// and notes), as the demo prints it.
pub fn per_object_table(run: &RunContext) -> String {
    let ev = run.evaluation;
    let recall = &ev.recall[ADD_OR_ADDS.name()];
    let mut out = String::new();
    out.push_str("| Object | ADD(-S) | Targets | Missed |\n|:--|--:|--:|--:|\n");
    for (&id, &value) in &recall.per_object {
        let name = run
            .dataset
            .objects
            .get(&id)
            .map_or_else(|| id.to_string(), |o| o.name());
        let mark = if ev.settings.symmetric_object_ids.contains(&id) {
            "*"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "| {name}{mark} ({id}) | {:.1} | {} | {} |",
            100.0 * value,
            ev.targets.get(&id).copied().unwrap_or(0),
            ev.missed.get(&id).copied().unwrap_or(0)
        );
    }
    let _ = writeln!(
        out,
        "| **Mean over objects** | **{:.1}** | | |",
        100.0 * recall.mean_object
    );
    let _ = writeln!(
        out,
        "| Mean over frames (weighted) | {:.1} | {} | {} |",
        100.0 * recall.overall,
        ev.target_count(),
        ev.missed_count()
    );
    out
}
