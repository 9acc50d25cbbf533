//! The scan -> a state: the paper's perception (x1..x4, `state_id`, [`perception`]), the
//! state designs ([`state`]) and the sensor layouts ([`sensor`]). Pure code. (The scan as a
//! layout's sensor would deliver it in the simulator is `crate::offline::view`.)

pub mod memory;
pub mod perception;
pub mod sector_map;
pub mod sensor;
pub mod sight_memory;
pub mod state;
