//! Combining tables into an ensemble (issue 21, `qavoid ensemble`): tables of one design trained
//! on different seeds, row by row into ONE table, which then flies like any other (the same
//! ranking, [`DesignTable::ranked`], and the same decision rule, `safety::choose`). A seed's
//! table knows only the rows its episodes reached, and ranks them by its own noise; the
//! ensemble reads each row from every member that visited it. The members are recorded in the
//! file ([`EnsembleRecord`], `meta.ensemble`) and shown by `qavoid inspect`.
//!
//! Two rules: `mean` (each column's value averaged over the members that visited the row) and
//! `vote` (each such member votes for its greedy column; ties, and the order of the columns
//! nobody voted for, by the mean values).

use crate::flight::policy::ensemble::{EnsembleMember, EnsembleRecord, EnsembleRule};
use crate::flight::policy::table::DesignTable;

/// The tables of `members` (each with the file it came from) combined by `rule`. They must be
/// of one design and one training config (seeds apart); the record is the first member's with
/// the ensemble added, its visits the members' summed.
pub fn combine(
    members: &[(DesignTable, String)],
    rule: EnsembleRule,
) -> Result<DesignTable, String> {
    let (first, _) = members
        .first()
        .ok_or("an ensemble needs at least one table")?;
    for (t, file) in &members[1..] {
        if t.design() != first.design() {
            return Err(format!(
                "{file}: another design than {} ({} vs {}): an ensemble combines tables of one design",
                members[0].1,
                t.design().summary(),
                first.design().summary()
            ));
        }
        if t.meta.config != first.meta.config || t.meta.ensemble.is_some() {
            return Err(format!(
                "{file}: another training config than {} (or itself an ensemble): an ensemble \
                 combines tables that differ only in their seed",
                members[0].1
            ));
        }
    }
    let mut meta = first.meta.clone();
    meta.interrupted = members.iter().any(|(t, _)| t.meta.interrupted);
    meta.ensemble = Some(EnsembleRecord {
        rule,
        members: members
            .iter()
            .map(|(t, file)| EnsembleMember {
                seed: t.meta.seed,
                file: file.clone(),
                visited_states: t.visited_states(),
            })
            .collect(),
    });
    let mut out = DesignTable::new(meta);
    let cols = out.actions();
    for s in 0..out.states() {
        let knowing: Vec<&DesignTable> = members
            .iter()
            .map(|(t, _)| t)
            .filter(|t| t.visits(s).iter().any(|&v| v > 0))
            .collect();
        if knowing.is_empty() {
            continue;
        }
        let mean: Vec<f64> = (0..cols)
            .map(|a| knowing.iter().map(|t| t.q(s, a)).sum::<f64>() / knowing.len() as f64)
            .collect();
        let value: Vec<f64> = match rule {
            EnsembleRule::Mean => mean,
            EnsembleRule::Vote => {
                let mut votes = vec![0.0; cols];
                for t in &knowing {
                    votes[t.ranked(s)[0]] += 1.0;
                }
                let lo = mean.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = mean.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let spread = if hi > lo { hi - lo } else { 1.0 };
                // votes first; within a vote count, the mean values (scaled below one vote)
                (0..cols)
                    .map(|a| votes[a] + 0.5 * (mean[a] - lo) / spread)
                    .collect()
            }
        };
        for (a, v) in value.into_iter().enumerate() {
            out.set(s, a, v);
            out.add_visits(s, a, knowing.iter().map(|t| t.visits(s)[a]).sum());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offline::train::long_flight::LongFlightConfig;

    fn table(seed: u64, rows: &[(usize, [f64; 3])]) -> DesignTable {
        let mut t = crate::offline::fixtures::design_table(LongFlightConfig::paper("w.toml"));
        t.meta.seed = seed;
        for (s, q) in rows {
            for (a, v) in q.iter().enumerate() {
                t.set(*s, a, *v);
            }
            t.visit(*s, 0);
        }
        t
    }

    #[test]
    fn the_mean_reads_each_row_from_the_members_that_visited_it() {
        let a = table(1, &[(0, [1.0, 3.0, 0.0]), (1, [5.0, 0.0, 0.0])]);
        let b = table(2, &[(0, [3.0, 1.0, 0.0])]);
        let c = table(3, &[(0, [2.0, 1.0, 9.0])]);
        let m = [(a, "a".into()), (b, "b".into()), (c, "c".into())];
        let e = combine(&m, EnsembleRule::Mean).unwrap();
        assert_eq!(e.row(0), &[2.0, 5.0 / 3.0, 3.0]);
        // row 1: only `a` knows it; its visits are summed
        assert_eq!(e.row(1), &[5.0, 0.0, 0.0]);
        assert_eq!((e.visits(0)[0], e.visits(1)[0]), (3, 1));
        assert_eq!(e.ranked(0)[0], 2);
        let rec = e.meta.ensemble.as_ref().unwrap();
        assert_eq!(
            rec.members.iter().map(|m| m.seed).collect::<Vec<_>>(),
            [1, 2, 3]
        );
        // THEN the vote: with d, two members' greedy column is forward (a's left, c's right:
        // one vote each, ranked by their means, 2.25 and 1.25)
        let d = table(4, &[(0, [4.0, 0.0, 0.0])]);
        let mut m = m.to_vec();
        m.push((d, "d".into()));
        let v = combine(&m, EnsembleRule::Vote).unwrap();
        assert_eq!(v.ranked(0), [0, 2, 1]);
        // and the record survives the file
        let back = DesignTable::from_json(&v.to_json(), std::path::Path::new("e.json")).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn members_of_another_design_or_config_are_refused() {
        let a = table(1, &[]);
        let mut cfg = LongFlightConfig::paper("w.toml");
        cfg.design.actions.headings_deg = vec![0.0, 90.0, -90.0];
        let b = crate::offline::fixtures::design_table(cfg);
        let e = combine(
            &[(a.clone(), "a".into()), (b, "b".into())],
            EnsembleRule::Mean,
        );
        assert!(e.unwrap_err().contains("another design"));
        let mut c = a.clone();
        c.meta.config = serde_json::json!({"other": 1});
        let e = combine(&[(a, "a".into()), (c, "c".into())], EnsembleRule::Mean);
        assert!(e.unwrap_err().contains("another training config"));
        assert!(combine(&[], EnsembleRule::Vote).is_err());
    }
}
