//! (netem: being built)
