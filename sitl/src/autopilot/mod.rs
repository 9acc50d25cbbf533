//! The MAVLink autopilot: modes, arming, offboard rules, failsafes (pure) and the server (I/O).
