//! MAVLink link: address string -> connection, codec (messages <-> our types), heartbeat.
