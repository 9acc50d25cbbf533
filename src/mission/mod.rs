//! The flight state machine: take-off -> avoid -> hold/land, with named failsafe timeouts.
