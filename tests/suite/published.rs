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
    let findings: Vec<Finding> = check(&built_in().unwrap())
        .into_iter()
        .filter(|f| f.table().0 != Benchmark::YcbVideo)
        .collect();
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
        Finding::ValueMismatch { benchmark: Benchmark::Linemod, method, obj_id: Some(12), value, other_value, .. }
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
    for c in columns
        .iter()
        .filter(|c| c.stated_mean.is_some() && c.recomputed_mean().is_some())
    {
        let ok = !flagged.contains(&(c.method.clone(), c.source.clone()));
        let diff = (c.recomputed_mean().unwrap() - c.stated_mean.unwrap()).abs();
        assert_eq!(ok, diff <= 0.1 + 1e-9, "{} {}", c.method, c.source);
    }
    assert_eq!(flagged.len(), 2);
}

#[test]
fn the_ycb_video_tables_have_the_papers_columns() {
    let columns = built_in().unwrap();
    let ycb: Vec<(&str, &str, usize, Option<f64>)> = columns
        .iter()
        .filter(|c| c.benchmark == Benchmark::YcbVideo)
        .map(|c| (c.metric, c.method.as_str(), c.values.len(), c.stated_all))
        .collect();
    let count = |metric: &str, method: &str| {
        ycb.iter()
            .filter(|c| c.0 == metric && c.1 == method)
            .count()
    };
    // PoseCNN+ICP from PoseCNN's, DenseFusion's and PVN3D's papers;
    // DenseFusion from its own and PVN3D's; PVN3D from its own and FFB6D's.
    assert_eq!(count("auc_adi", "PoseCNN+ICP"), 3);
    assert_eq!(count("auc_adi", "DenseFusion (iterative)"), 2);
    assert_eq!(count("auc_adi", "PVN3D"), 2);
    assert_eq!(count("auc_ad", "FFB6D"), 1);
    assert_eq!(count("adi_2cm", "DenseFusion (iterative)"), 1);
    // Every per-object column has the 21 objects; FFB6D+ICP gives only ALL.
    for c in &ycb {
        assert!(c.3.is_some(), "{c:?}");
        assert!(c.2 == 21 || (c.1 == "FFB6D+ICP" && c.2 == 0), "{c:?}");
    }
    // ADD(-S) never exceeds ADD-S within one source, and equals it on
    // PoseCNN's five symmetric objects.
    let symmetric = Benchmark::YcbVideo.published_symmetric_ids();
    assert_eq!(symmetric, [13, 16, 19, 20, 21]);
    for ad in columns
        .iter()
        .filter(|c| c.benchmark == Benchmark::YcbVideo && c.metric == "auc_ad")
    {
        let adi = columns
            .iter()
            .find(|c| c.metric == "auc_adi" && c.method == ad.method && c.source == ad.source)
            .unwrap_or_else(|| panic!("no ADD-S column for {} ({})", ad.method, ad.source));
        assert!(
            ad.stated_all.unwrap() <= adi.stated_all.unwrap(),
            "{}",
            ad.method
        );
        for (id, v) in &ad.values {
            let s = adi.values[id];
            assert!(*v <= s, "{} object {id}: {v} > {s}", ad.method);
            if symmetric.contains(id) {
                assert_eq!(*v, s, "{} object {id}", ad.method);
            }
        }
    }
}

#[test]
fn the_ycb_video_sources_that_disagree_are_found() {
    let findings: Vec<Finding> = check(&built_in().unwrap())
        .into_iter()
        .filter(|f| f.table().0 == Benchmark::YcbVideo)
        .collect();
    let mismatches = |method: &str, a: &str, b: &str| {
        findings
            .iter()
            .filter(|f| {
                matches!(f, Finding::ValueMismatch { method: m, source, other_source, .. }
                    if m == method && source.starts_with(a) && other_source.starts_with(b))
            })
            .count()
    };
    // Only ADD-S AUCs disagree; every stated value is a value over all
    // targets, which the rows cannot check.
    assert!(
        findings.iter().all(|f| f.table().1 == "auc_adi"),
        "{findings:#?}"
    );
    // PoseCNN's own table against the copies in DenseFusion's and PVN3D's
    // (which agree but for the mug, 95.0 against 94.9).
    assert_eq!(
        mismatches("PoseCNN+ICP", "PoseCNN paper", "DenseFusion paper"),
        13
    );
    assert_eq!(
        mismatches("PoseCNN+ICP", "PoseCNN paper", "PVN3D paper"),
        13
    );
    assert_eq!(
        mismatches("PoseCNN+ICP", "DenseFusion paper", "PVN3D paper"),
        1
    );
    // PVN3D's DenseFusion column is not DenseFusion's: 20 of 22 values differ.
    assert_eq!(
        mismatches(
            "DenseFusion (iterative)",
            "DenseFusion paper",
            "PVN3D paper"
        ),
        20
    );
    assert_eq!(findings.len(), 47);
    let described: Vec<String> = findings.iter().map(Finding::describe).collect();
    for expected in [
        "PoseCNN+ICP, object 13: 78.3 in PoseCNN paper table II (RSS 2018; arXiv 1711.00199), \
         81.0 in DenseFusion paper table 1 (CVPR 2019; arXiv 1901.04780)",
        "PoseCNN+ICP, object 16: 90.5 in PoseCNN paper table II (RSS 2018; arXiv 1711.00199), \
         87.6 in DenseFusion paper table 1 (CVPR 2019; arXiv 1901.04780)",
        "DenseFusion (iterative), all targets: 93.1 in DenseFusion paper table 1 (CVPR 2019; \
         arXiv 1901.04780), 93.2 in PVN3D paper table 1 (CVPR 2020; arXiv 1911.04231)",
    ] {
        assert!(
            described.iter().any(|d| d == expected),
            "{expected}\n{described:#?}"
        );
    }
}
