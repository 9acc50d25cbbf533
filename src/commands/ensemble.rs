//! `qavoid ensemble --qtables A B ... --out FILE`: tables of one design trained on different
//! seeds combined into one table (issue 21, [`qavoid::offline::ensemble`]), which every
//! command then flies, evaluates and inspects like any other table.

use std::path::PathBuf;

use qavoid::flight::policy::ensemble::EnsembleRule;
use qavoid::offline::ensemble::combine;

use crate::commands::common::InputError;

/// Arguments of `qavoid ensemble`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The members (qtable.json of one design, seeds apart).
    #[arg(long, num_args = 1.., required = true, value_name = "FILES")]
    pub qtables: Vec<PathBuf>,
    /// `mean`: each value averaged over the members that visited the row; `vote`: each such
    /// member votes for its greedy move.
    #[arg(long, default_value = "mean", value_parser = ["mean", "vote"])]
    pub rule: String,
    /// Where to write the combined table.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    qavoid_sitl::contract::config::check_output_file(&args.out)?;
    let mut members = Vec::new();
    for p in &args.qtables {
        if let Some(why) = super::common::not_a_table(p) {
            return Err(InputError(why).into());
        }
        let t = qavoid::offline::provenance::load_table(p)?;
        members.push((t, p.display().to_string()));
    }
    let rule = match args.rule.as_str() {
        "vote" => EnsembleRule::Vote,
        _ => EnsembleRule::Mean,
    };
    let t = combine(&members, rule).map_err(InputError)?;
    t.save(&args.out)?;
    println!(
        "{}: the {} of {} tables ({} of {} states visited by any)",
        args.out.display(),
        rule.name(),
        members.len(),
        t.visited_states(),
        t.states()
    );
    Ok(())
}
