//! A design: what a table's rows, columns and inputs mean (state, actions, sensor layout).
//! All that flight needs of a table's record; the training config around it is
//! [`crate::design::config::LongFlightConfig`].

use std::path::Path;

use qavoid_sitl::contract::config::ConfigError;

use crate::design::actions::ActionDesign;
use crate::design::sensor::SensorLayout;
use crate::design::state::StateDesign;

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
        }
    }
}

impl Design {
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.state.validate(path, "design.state")?;
        self.actions.validate(path, "design.actions")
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
        format!(
            "{st}; {} moves {:?}° L {} m{}; {}",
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
