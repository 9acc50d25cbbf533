//! The decision rule of a [`DesignTable`], the one flight, evaluation and (with the shield)
//! training fly: scan (as delivered) -> row -> columns best first (greedy, ties in column order)
//! -> next poses; then [`choose`]: the first move the shield lets through
//! ([`crate::mission::shield_blocked`], the flight's rule), or the flight's turn in place when
//! every move is blocked.

use std::collections::HashSet;
use std::sync::{Mutex, OnceLock};

use qavoid_sitl::lidar::Scan;

use crate::design::{DesignTable, StateEncoder};
use crate::mission::{shield_blocked, turn_in_place, Candidate, Policy, Pose, Proposal};

/// One decision: the row seen and the moves, best first (column, next pose).
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub row: usize,
    pub moves: Vec<(usize, Pose)>,
}

/// What is flown after the shield looked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Choice {
    /// A column of the table and its next pose (`overridden`: not the policy's first choice).
    Move {
        col: usize,
        next: Pose,
        overridden: bool,
    },
    /// Every move was blocked: the flight's turn in place.
    TurnInPlace(Pose),
}

/// The shield's pick among `moves` (best first) on `scan` from `pose`; `shield_m = None` takes
/// the first.
pub fn choose(moves: &[(usize, Pose)], scan: &Scan, pose: &Pose, shield_m: Option<f64>) -> Choice {
    let pick = match shield_m {
        None => moves.first(),
        Some(d) => moves
            .iter()
            .find(|(_, next)| shield_blocked(scan, pose, next, d).is_none()),
    };
    match pick {
        Some(&(col, next)) => Choice::Move {
            col,
            next,
            overridden: moves.first().map(|m| m.0) != Some(col),
        },
        None => Choice::TurnInPlace(turn_in_place(pose)),
    }
}

/// A table's greedy policy.
#[derive(Debug, Clone)]
pub struct DesignPolicy {
    pub table: DesignTable,
    encoder: StateEncoder,
    names: Vec<&'static str>,
}

/// Column names as `&'static str` for [`Candidate`]: each distinct name is stored once for
/// the life of the process (a handful of names: a bounded set, not a leak per decision).
fn interned(name: String) -> &'static str {
    static NAMES: OnceLock<Mutex<HashSet<&'static str>>> = OnceLock::new();
    let mut set = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    if let Some(s) = set.get(name.as_str()) {
        return s;
    }
    let s: &'static str = Box::leak(name.into_boxed_str());
    set.insert(s);
    s
}

impl DesignPolicy {
    pub fn new(table: DesignTable) -> Self {
        let encoder = StateEncoder::new(&table.design().state);
        let a = &table.design().actions;
        let names = (0..a.count()).map(|i| interned(a.name(i))).collect();
        Self {
            table,
            encoder,
            names,
        }
    }

    /// The row of a (delivered) scan.
    pub fn row(&mut self, scan: &Scan) -> usize {
        self.encoder.encode(scan)
    }

    /// The moves of row `row` from `pose`, best first.
    pub fn moves(&self, row: usize, pose: &Pose) -> Vec<(usize, Pose)> {
        let a = &self.table.design().actions;
        self.table
            .ranked(row)
            .into_iter()
            .map(|col| {
                let (p, yaw) = a.next_pose(col, pose.pos_ned_m, pose.yaw_rad);
                (
                    col,
                    Pose {
                        pos_ned_m: p,
                        yaw_rad: yaw,
                    },
                )
            })
            .collect()
    }

    /// Scan -> row -> moves best first.
    pub fn decide(&mut self, scan: &Scan, pose: &Pose) -> Decision {
        let row = self.row(scan);
        Decision {
            row,
            moves: self.moves(row, pose),
        }
    }
}

impl Policy for DesignPolicy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let d = self.decide(scan, pose);
        Proposal {
            // eq. 6 for the paper design; the row number for other designs
            state_id: match &self.table.design().state {
                crate::design::StateDesign::Paper(_) => {
                    crate::perception::State::from_index(d.row).map_or(d.row as u32, |s| s.id())
                }
                _ => d.row as u32,
            },
            candidates: d
                .moves
                .into_iter()
                .map(|(col, next)| Candidate {
                    action: self.names[col],
                    next,
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::table::DesignMeta;
    use crate::design::LongFlightConfig;
    use crate::mission::qpolicy::QPolicy;
    use qavoid_sitl::lidar::Beam;
    use qavoid_sitl::math::Vec3;

    #[test]
    fn the_paper_design_proposes_exactly_what_qpolicy_proposes() {
        // GIVEN a paper table with values, as a v1 QTable and as the paper design
        let mut old = crate::agent::QTable::new(crate::agent::qtable::tests::meta());
        for i in 0..144 {
            let s = crate::perception::State::from_index(i).unwrap();
            old.set(
                s,
                crate::agent::Action::ALL[(i * 7) % 3],
                ((i * 13) % 5) as f64,
            );
        }
        let mut q = QPolicy::new(old.clone());
        let mut d = DesignPolicy::new(DesignTable::from_paper(&old));
        let pose = Pose {
            pos_ned_m: Vec3::new(1.0, 2.0, -2.0),
            yaw_rad: 0.7,
        };
        for k in 0..40 {
            let scan = Scan {
                beams: (0..72)
                    .map(|i| Beam {
                        angle_deg: qavoid_sitl::math::wrap_180(2.5 + 5.0 * i as f64),
                        range_m: ((i * 31 + k * 17) % 11 < 3).then_some(1.0 + ((i + k) % 7) as f64),
                    })
                    .collect(),
                max_range_m: 8.0,
            };
            // THEN both give the same state, the same moves in the same order, same names
            assert_eq!(d.propose(&scan, &pose), q.propose(&scan, &pose), "scan {k}");
        }
    }

    #[test]
    fn the_shield_takes_the_first_clear_move_and_turns_when_none_is() {
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.actions.headings_deg = vec![0.0, 90.0, -90.0];
        let t = DesignTable::new(DesignMeta {
            config,
            sim: Default::default(),
            seed: 1,
            episodes: 0,
            interrupted: false,
            worlds: vec![],
        });
        let p = DesignPolicy::new(t);
        let pose = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let moves = p.moves(0, &pose);
        let beam = |g: f64, r: f64| Beam {
            angle_deg: g,
            range_m: Some(r),
        };
        // something 1 m dead ahead: forward is blocked at 1.5 m, +90 (left) is next
        let scan = Scan {
            beams: vec![beam(0.0, 1.0)],
            max_range_m: 8.0,
        };
        assert!(matches!(
            choose(&moves, &scan, &pose, Some(1.5)),
            Choice::Move {
                col: 1,
                overridden: true,
                ..
            }
        ));
        assert!(matches!(
            choose(&moves, &scan, &pose, None),
            Choice::Move {
                col: 0,
                overridden: false,
                ..
            }
        ));
        let boxed = Scan {
            beams: vec![beam(0.0, 1.0), beam(90.0, 1.0), beam(-90.0, 1.0)],
            max_range_m: 8.0,
        };
        assert_eq!(
            choose(&moves, &boxed, &pose, Some(1.5)),
            Choice::TurnInPlace(turn_in_place(&pose))
        );
    }
}
