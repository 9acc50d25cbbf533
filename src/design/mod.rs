//! The state and action design study (issue 11): a table's state, actions and sensor layout
//! as config choices ([`Design`]), the long-flight training config ([`LongFlightConfig`],
//! `configs/long-flight.toml`), the table of a design ([`DesignTable`], `qtable.json` format
//! version 2, which also reads the paper's version 1), the policy that flies it through
//! `safety::choose` ([`DesignPolicy`]) and the trainer ([`train`]).
//!
//! Every default is the paper's: the default [`Design`] is the paper's 144 states x 3 moves.
//! Pure code apart from reading and writing the table file; time and randomness are arguments.
//!
//! What flies (`actions`, `policy`, `sensor`, `spec`, `state`, `table`) imports from the
//! simulator crate only its contract; the offline side (`fly`: one decision in the
//! environment, `train`, `view`: the scan as the vehicle would deliver it) uses the simulator.

pub mod actions;
pub mod config;
pub mod cruise;
pub mod cruise_env;
pub mod cruise_eval;
pub mod cruise_flight;
pub mod cruise_plot;
pub mod cruise_policy;
pub mod cruise_reward;
pub mod cruise_stats;
pub mod cruise_train;
pub mod fly;
pub mod policy;
pub mod sensor;
pub mod spec;
pub mod state;
pub mod table;
pub mod train;
pub mod train_seeds;
pub mod view;

pub use actions::ActionDesign;
pub use config::LongFlightConfig;
pub use policy::DesignPolicy;
pub use sensor::SensorLayout;
pub use spec::Design;
pub use state::{StateDesign, StateEncoder};
pub use table::DesignTable;
pub use view::SensorView;
