//! A design: what a table's rows, columns and inputs mean (state, actions, sensor layout, and
//! for a goal-conditioned table where the goal lies). All that flight needs of a table's
//! record; the training config around it is [`crate::offline::train::long_flight::LongFlightConfig`].

use std::path::Path;

use qavoid_sitl::contract::config::ConfigError;

use crate::flight::goal::features::GoalStateDesign;
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::cruise::CruiseDesign;
use crate::flight::sense::memory::MemoryDesign;
use crate::flight::sense::sensor::SensorLayout;
use crate::flight::sense::state::{StateDesign, MAX_STATES};

/// What a table's rows, columns and inputs mean.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    #[serde(default)]
    pub state: StateDesign,
    #[serde(default)]
    pub actions: ActionDesign,
    /// The lidar layout trained on (the paper trained on the simulator's 360 beams).
    #[serde(default = "default_sensor")]
    pub sensor: SensorLayout,
    /// Goal-conditioned (issue 12): the goal's bearing sector and distance bin are one more
    /// digit of the row ([`GoalStateDesign::row`]). `None`: the paper's goal-free agent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<GoalStateDesign>,
    /// Cruise mode (issue 19): decisions on the move at a fixed rate, the columns are
    /// [`CruiseDesign`]'s headings x speeds (`[design.actions]` is then not flown), the state
    /// reads the room beyond the stopping distance. `None`: the paper's stop-and-go moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cruise: Option<CruiseDesign>,
    /// What the row remembers of the previous decision (issue 21): more digits after the
    /// obstacle state's ([`MemoryDesign`]); off (and not written) by default.
    #[serde(default, skip_serializing_if = "MemoryDesign::is_off")]
    pub memory: MemoryDesign,
    /// Flying, rank the moves training never tried in a row after every move it tried there
    /// ([`crate::flight::policy::table::DesignTable::ranked`]; issue 21): an untried move keeps
    /// the table's initial 0, which beats every tried move of negative value, so in a rare
    /// row the greedy move is the one nothing is known of. Training is unchanged (its
    /// ε-greedy still tries them first). Off (the paper's rule) by default.
    #[serde(default, skip_serializing_if = "is_false")]
    pub untried_last: bool,
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn default_sensor() -> SensorLayout {
    SensorLayout::Beams360
}

impl Default for Design {
    fn default() -> Self {
        Self {
            state: StateDesign::default(),
            actions: ActionDesign::default(),
            sensor: default_sensor(),
            goal: None,
            cruise: None,
            memory: MemoryDesign::default(),
            untried_last: false,
        }
    }
}

impl Design {
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.state.validate(path, "design.state")?;
        self.actions.validate(path, "design.actions")?;
        self.memory.validate(path, "design.memory")?;
        if let Some(c) = &self.cruise {
            c.validate(path, "design.cruise")?;
            // The cruise policy reads no memory: a design asking for it would fly without.
            qavoid_sitl::contract::config::Check::new(path).require(
                self.memory.is_off(),
                "design.memory",
                self.memory.count() as f64,
                "a cruise table remembers nothing between decisions: leave `[design.memory]` out",
            )?;
        }
        if let Some(g) = &self.goal {
            g.validate(path, "design.goal")?;
            let n = self.obstacle_rows() as u128 * g.count() as u128;
            qavoid_sitl::contract::config::Check::new(path).require(
                n <= MAX_STATES as u128,
                "design.goal.sectors",
                g.sectors as f64,
                &format!(
                    "the obstacle state's {} rows x {} goal digits = {n} rows; at most \
                     {MAX_STATES} (fewer goal sectors or bins, or a smaller obstacle state)",
                    self.obstacle_rows(),
                    g.count()
                ),
            )?;
        }
        let n = self.obstacle_rows() as u128;
        qavoid_sitl::contract::config::Check::new(path).require(
            n <= MAX_STATES as u128,
            "design.memory",
            self.memory.count() as f64,
            &format!("the state with its memory digits has {n} rows; at most {MAX_STATES}"),
        )?;
        Ok(())
    }

    /// A row in words: the obstacle state's ([`crate::flight::sense::state::describe_row`]) and, for a
    /// goal-conditioned table, the goal's bearing sector and distance bin (`g:2/1`).
    pub fn describe_row(&self, row: usize) -> String {
        let obstacle = |r: usize| {
            let m = self.memory.count();
            format!(
                "{}{}",
                crate::flight::sense::state::describe_row(&self.state, r / m),
                self.memory.describe(r % m)
            )
        };
        match &self.goal {
            None => obstacle(row),
            Some(g) => {
                let n = g.count().max(1);
                let (o, digit) = (row / n, row % n);
                let bins = g.distance_bins_m.len() + 1;
                format!("{} g:{}/{}", obstacle(o), digit / bins, digit % bins)
            }
        }
    }

    /// The row of the left-right mirror image of the scene behind `row` (`training.mirror`,
    /// issue 21): the obstacle state's, the memory's and the goal's digits each mirrored
    /// ([`StateDesign::mirror_row`]).
    pub fn mirror_row(&self, row: usize) -> usize {
        let g = self.goal.as_ref().map_or(1, |g| g.count());
        let (obstacle, goal) = (row / g, row % g);
        let m = self.memory.count();
        let (state, memory) = (obstacle / m, obstacle % m);
        let obstacle = self.memory.row(
            self.state.mirror_row(state),
            self.memory.mirror_digit(memory),
        );
        match &self.goal {
            None => obstacle,
            Some(d) => d.row(obstacle, d.mirror_digit(goal)),
        }
    }

    /// The column flying the mirror image of column `i`; `None` if there is none.
    pub fn mirror_column(&self, i: usize) -> Option<usize> {
        match &self.cruise {
            Some(c) => c.mirror_column(i),
            None => self.actions.mirror_column(i),
        }
    }

    /// Whether the design can learn from mirror images: every column has its mirror (a
    /// heading of +30° needs one of -30°). The error names the first that has not.
    pub fn mirror_check(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        let missing = (0..self.columns()).find(|&i| self.mirror_column(i).is_none());
        qavoid_sitl::contract::config::Check::new(path).require(
            missing.is_none(),
            field,
            true,
            &format!(
                "learning from mirror images needs every move's mirror image, but column {} \
                 (`{}`) has none: add the heading the other way to the design's headings, or \
                 set {field} = false",
                missing.unwrap_or(0),
                self.column_name(missing.unwrap_or(0))
            ),
        )
    }

    /// Rows before a goal's digit: the obstacle state's times its memory digits.
    pub fn obstacle_rows(&self) -> usize {
        self.state.count() * self.memory.count()
    }

    /// Rows of the table: [`Design::obstacle_rows`], times the goal digits when
    /// goal-conditioned.
    pub fn rows(&self) -> usize {
        self.obstacle_rows() * self.goal.as_ref().map_or(1, |g| g.count())
    }

    /// Columns of the table: the cruise design's when it is one, else the moves'.
    pub fn columns(&self) -> usize {
        self.cruise
            .as_ref()
            .map_or(self.actions.count(), |c| c.count())
    }

    /// Column `i`'s name in files and logs (see [`Design::columns`]).
    pub fn column_name(&self, i: usize) -> String {
        self.cruise
            .as_ref()
            .map_or_else(|| self.actions.name(i), |c| c.name(i))
    }

    /// `design.name`, short, for tables and plots.
    pub fn summary(&self) -> String {
        let st = match &self.state {
            StateDesign::Paper(_) => "paper 144".to_string(),
            StateDesign::Sectors(s) => format!(
                "{}z/{}°{}{} bins {:?}",
                s.zones,
                s.fov_deg,
                if s.rear { "+rear" } else { "" },
                if s.nearest_side { "+side" } else { "" },
                s.bins_m
            ),
        };
        let a = &self.actions;
        if let Some(c) = &self.cruise {
            let goal = self.goal.as_ref().map_or(String::new(), |g| {
                format!(
                    " + goal {} sectors, bins {:?}",
                    g.sectors, g.distance_bins_m
                )
            });
            return format!(
                "{st}{goal}; cruise {} Hz, headings {:?}° from the {}{} x speeds {:?} m/s{}, \
                 brake {} m/s²{} after {} s + {} m{}; {}",
                c.decision_hz,
                c.headings_deg,
                match c.heading_from {
                    crate::flight::policy::cruise::HeadingFrom::Vehicle => "heading",
                    crate::flight::policy::cruise::HeadingFrom::Goal => "goal",
                },
                c.bend.map_or(String::new(), |b| format!(
                    " (bent up to {}° in {}° steps)",
                    b.max_deg, b.step_deg
                )),
                c.speeds_mps,
                match c.speed {
                    crate::flight::policy::cruise::SpeedChoice::Table => "",
                    crate::flight::policy::cruise::SpeedChoice::Clearance => " by clearance",
                },
                c.brake.decel_mps2,
                if c.brake.vehicle_decel_fraction > 0.0 {
                    format!(
                        " (or {:.0}% of the vehicle's limit)",
                        100.0 * c.brake.vehicle_decel_fraction
                    )
                } else {
                    String::new()
                },
                c.brake.latency_s,
                c.brake.margin_m,
                if c.brake.sight_memory_s > 0.0 {
                    format!(", sight remembered {} s", c.brake.sight_memory_s)
                } else {
                    String::new()
                } + &if c.brake.latency_accel_mps2 > 0.0 {
                    format!(
                        ", speeding up {} m/s² through the latency",
                        c.brake.latency_accel_mps2
                    )
                } else {
                    String::new()
                },
                self.sensor.name()
            );
        }
        let goal = self.goal.as_ref().map_or(String::new(), |g| {
            format!(
                " + goal {} sectors, bins {:?}",
                g.sectors, g.distance_bins_m
            )
        });
        let m = &self.memory;
        let memory = match (m.previous_turn, m.nearest_trend_m > 0.0) {
            (false, false) => String::new(),
            (turn, trend) => format!(
                " + memory{}{}",
                if turn { " turn" } else { "" },
                if trend {
                    format!(
                        " trend {} m within {} m",
                        m.nearest_trend_m, m.trend_within_m
                    )
                } else {
                    String::new()
                }
            ),
        };
        let untried = if self.untried_last {
            " (untried moves last)"
        } else {
            ""
        };
        format!(
            "{st}{memory}{goal}; {} moves {:?}° L {} m{}{untried}; {}",
            a.count(),
            a.headings_deg,
            a.step_m,
            if a.turns_in_place_deg.is_empty() {
                String::new()
            } else {
                format!(" turns {:?}", a.turns_in_place_deg)
            },
            self.sensor.name()
        )
    }
}
