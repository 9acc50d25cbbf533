//! `qavoid inspect`: a Q-table file (either version, any design) in words: where it came from,
//! then every state decoded (for the paper design x1..x4 and state_id, the paper's way; for
//! any other design its row in words), its Q values, visits and greedy action.

use std::path::PathBuf;

use qavoid::flight::policy::actions::Action;
use qavoid::flight::policy::table::DesignTable;
use qavoid::flight::sense::perception::State;
use qavoid::flight::sense::state::StateDesign;

/// Arguments of `qavoid inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The table (qtable.json).
    #[arg(long, value_name = "FILE")]
    pub qtable: PathBuf,
}

/// A table of the paper design (144 x 3, no goal) as the paper's text; `None` for any other.
pub fn render_paper(t: &DesignTable) -> Option<String> {
    let d = t.design();
    let StateDesign::Paper(perception) = &d.state else {
        return None;
    };
    let geometry = d.actions.paper_geometry()?;
    if d.goal.is_some() || t.states() != State::COUNT {
        return None;
    }
    let m = &t.meta;
    let fidelity = qavoid::offline::provenance::paper_config(m)
        .map(|c| format!("{:?}", c.sim.fidelity))
        .unwrap_or_else(|e| e.to_string());
    let world_path = qavoid::offline::provenance::design_config(m)
        .ok()
        .and_then(|c| c.worlds.first().and_then(|w| w.file.clone()))
        .map_or("-".to_string(), |p| p.display().to_string());
    let mut s = format!(
        "Q-table: world `{}` ({}), seed {}, {} episodes{}, {} fidelity, L = {} m, turn = {}°\n\
         x1/x2: nearest return left/right: 0 < {} m, 1 < {} m, 2 farther or none; x3/x4: zones \
         right/left: 0 inner, 1 outer, 2 both, 3 none\n\n",
        m.worlds.join(", "),
        world_path,
        m.seed,
        m.episodes,
        if m.interrupted { " (interrupted)" } else { "" },
        fidelity,
        geometry.step_m,
        geometry.turn_deg,
        perception.bins_m[0],
        perception.bins_m[1],
    );
    s.push_str(
        "state  x1 x2 x3 x4 |  Q forward     Q left    Q right | visits F/L/R     | greedy\n",
    );
    let mut visited = 0;
    for i in 0..State::COUNT {
        let st = State::from_index(i).expect("i < State::COUNT");
        let q = t.row(i);
        let v = t.visits(i);
        let any = v.iter().any(|x| *x > 0);
        visited += any as usize;
        s.push_str(&format!(
            "{:04}    {}  {}  {}  {} | {:>10.3} {:>10.3} {:>10.3} | {:>5} {:>5} {:>5} | {}\n",
            st.id(),
            st.x1,
            st.x2,
            st.x3,
            st.x4,
            q[0],
            q[1],
            q[2],
            v[0],
            v[1],
            v[2],
            if any {
                Action::ALL[t.ranked(i)[0]].name()
            } else {
                "(never visited)"
            }
        ));
    }
    let counts = Action::ALL.map(|a| {
        (0..State::COUNT)
            .filter(|&i| t.visits(i).iter().any(|x| *x > 0) && t.ranked(i)[0] == a.index())
            .count()
    });
    s.push_str(&format!(
        "\n{visited} of 144 states visited; greedy: forward {}, left {}, right {}\n",
        counts[0], counts[1], counts[2]
    ));
    Some(s)
}

/// Any table as text: its design, then every visited row decoded
/// ([`qavoid::flight::sense::state::describe_row`]) with its values, visits and greedy column.
pub fn render_design(t: &DesignTable) -> String {
    let d = t.design();
    let m = &t.meta;
    let mirrored = qavoid::offline::provenance::design_config(m).is_ok_and(|c| c.training.mirror);
    let mut s = format!(
        "Q-table (design): {}
{} states x {} actions, seed {}, {} episodes{}{}, {} fidelity, \
         trained on {} world(s)\nrow state | {}\n",
        d.summary(),
        t.states(),
        t.actions(),
        m.seed,
        m.episodes,
        if m.interrupted { " (interrupted)" } else { "" },
        if mirrored {
            " (each move learned with its mirror image too)"
        } else {
            ""
        },
        qavoid::offline::provenance::design_config(m)
            .map(|c| format!("{:?}", c.sim.fidelity))
            .unwrap_or_else(|e| e.to_string()),
        m.worlds.len(),
        (0..t.actions())
            .map(|a| format!("Q/visits {}", d.column_name(a)))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    for r in (0..t.states()).filter(|&r| t.visits(r).iter().any(|v| *v > 0)) {
        let cells: Vec<String> = t
            .row(r)
            .iter()
            .zip(t.visits(r))
            .map(|(q, v)| format!("{q:>9.3} {v:>6}"))
            .collect();
        s.push_str(&format!(
            "{r} {} | {} | greedy {}\n",
            d.describe_row(r),
            cells.join(" | "),
            d.column_name(t.ranked(r)[0])
        ));
    }
    s.push_str(&format!(
        "\n{} of {} states visited\n",
        t.visited_states(),
        t.states()
    ));
    s
}

/// An ensemble's rule and members (`qavoid ensemble`), one line each; empty for a table of
/// one seed.
pub fn render_ensemble(t: &DesignTable) -> String {
    let Some(e) = &t.meta.ensemble else {
        return String::new();
    };
    let mut s = format!(
        "Ensemble: the {} of {} tables (values below are the combined ones)
",
        e.rule.name(),
        e.members.len()
    );
    for m in &e.members {
        s.push_str(&format!(
            "  member seed {} ({} states visited): {}
",
            m.seed, m.visited_states, m.file
        ));
    }
    s
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(why) = super::common::not_a_table(&args.qtable) {
        return Err(super::common::InputError(why).into());
    }
    // A table of the paper design is printed the paper's way; any other row by row.
    let t = qavoid::offline::provenance::load_table(&args.qtable)?;
    print!("{}", render_ensemble(&t));
    print!("{}", render_paper(&t).unwrap_or_else(|| render_design(&t)));
    Ok(())
}
