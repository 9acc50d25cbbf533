//! The PX4-like control cascade, one file per loop: position -> velocity -> attitude -> rate -> mixer.
