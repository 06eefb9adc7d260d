//! The columns of every evaluation file are those of its row struct, and docs/cli.md lists
//! exactly them.

use sylva_eval::compare::ComparisonRow;
use sylva_eval::nbv::{NbvStepRow, NbvSummaryRow};
use sylva_eval::records::columns;
use sylva_eval::task::files::StepRow;
use sylva_eval::task::{EpisodeRow, SummaryRow};

fn doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/cli.md")).unwrap()
}

fn listed(doc: &str, cols: &[String]) -> bool {
    doc.contains(&format!("`{}`", cols.join(",")))
}

#[test]
fn docs_list_every_file_s_columns() {
    let doc = doc();
    for (file, cols) in [
        ("episodes.csv", columns::<EpisodeRow>()),
        ("steps.csv", columns::<StepRow>()),
        ("comparisons.csv", columns::<ComparisonRow>()),
        ("NBV-XP steps.csv", columns::<NbvStepRow>()),
        ("NBV-XP summary.csv", columns::<NbvSummaryRow>()),
    ] {
        assert!(listed(&doc, &cols), "docs/cli.md does not list the columns of {file}: {}", cols.join(","));
    }
    // The task summary in three lists: the means, the intervals, the differences.
    let s = columns::<SummaryRow>();
    assert_eq!(s.len(), 47);
    for part in [&s[..12], &s[12..26], &s[26..]] {
        assert!(listed(&doc, part), "docs/cli.md does not list {}", part.join(","));
    }
}
