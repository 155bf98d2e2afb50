//! The published tables shipped in `data/published/` are checked, not
//! trusted: the mismatches found in the paper's tables are pinned here.

use posebench::published::{Benchmark, Finding, built_in, check};

#[test]
fn the_built_in_tables_have_every_column_of_the_papers_tables() {
    let columns = built_in().unwrap();
    let methods = |b: Benchmark| -> Vec<(String, usize, Option<f64>)> {
        columns
            .iter()
            .filter(|c| c.benchmark == b)
            .map(|c| (c.method.clone(), c.values.len(), c.stated_mean))
            .collect()
    };
    let linemod = methods(Benchmark::Linemod);
    let names: Vec<&str> = linemod.iter().map(|m| m.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "BB8",
            "Pix2Pose",
            "PVNet",
            "PoseCNN",
            "DenseFusion",
            "DPOD",
            "Paper",
            "DenseFusion",
            "PVN3D"
        ]
    );
    assert!(linemod.iter().all(|m| m.1 == 13 && m.2.is_some()));
    let occlusion = methods(Benchmark::Occlusion);
    assert_eq!(
        occlusion,
        [
            ("PoseCNN".to_string(), 8, Some(24.9)),
            ("Pix2Pose".to_string(), 8, Some(32.0)),
            ("PVNet".to_string(), 8, Some(40.8)),
            ("DPOD".to_string(), 0, Some(47.3)),
            ("Paper".to_string(), 8, Some(52.6)),
        ]
    );
}

#[test]
fn the_mismatches_in_the_papers_tables_are_found() {
    let findings = check(&built_in().unwrap());
    let described: Vec<String> = findings.iter().map(Finding::describe).collect();
    assert_eq!(findings.len(), 4, "{described:#?}");
    // Table I's DenseFusion column: its mean is DenseFusion's own (94.29), not its rows'.
    assert!(matches!(
        &findings[0],
        Finding::MeanMismatch { benchmark: Benchmark::Linemod, method, stated, recomputed, .. }
            if method == "DenseFusion" && *stated == 94.3 && (recomputed - 93.8923).abs() < 1e-3
    ));
    // Table III's DPOD gives only a mean.
    assert!(matches!(
        &findings[1],
        Finding::MeanUnchecked { benchmark: Benchmark::Occlusion, method, stated, .. }
            if method == "DPOD" && *stated == 47.3
    ));
    // Table III's own mean: 52.6 stated, 53.025 from the rows.
    assert!(matches!(
        &findings[2],
        Finding::MeanMismatch { benchmark: Benchmark::Occlusion, method, stated, recomputed, .. }
            if method == "Paper" && *stated == 52.6 && (recomputed - 53.025).abs() < 1e-9
    ));
    // Holepuncher: 86.9 in table I, 92.1 in DenseFusion's own table.
    assert!(matches!(
        &findings[3],
        Finding::ValueMismatch { benchmark: Benchmark::Linemod, method, obj_id: 12, value, other_value, .. }
            if method == "DenseFusion" && *value == 86.9 && *other_value == 92.1
    ));
    assert_eq!(
        described[3],
        "DenseFusion, object 12: 86.9 in paper table I (3D Point-to-Keypoint Voting Network; shared/paper), \
         92.1 in DenseFusion README result table (iterative refinement)"
    );
}

#[test]
fn every_other_stated_mean_follows_from_its_rows() {
    // PVN3D's 99.4 and DenseFusion's own 94.3 are right; so are BB8 ... DPOD
    // and the paper's 98.7 in table I, and PoseCNN, Pix2Pose, PVNet in table III.
    let columns = built_in().unwrap();
    let flagged: Vec<(String, String)> = check(&columns)
        .iter()
        .filter_map(|f| match f {
            Finding::MeanMismatch { method, source, .. } => Some((method.clone(), source.clone())),
            _ => None,
        })
        .collect();
    for c in columns.iter().filter(|c| c.recomputed_mean().is_some()) {
        let ok = !flagged.contains(&(c.method.clone(), c.source.clone()));
        let diff = (c.recomputed_mean().unwrap() - c.stated_mean.unwrap()).abs();
        assert_eq!(ok, diff <= 0.1 + 1e-9, "{} {}", c.method, c.source);
    }
    assert_eq!(flagged.len(), 2);
}
