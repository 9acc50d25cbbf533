//! What a flight gives the outside while it flies: the samples the loop publishes
//! ([`sample::Sample`], [`sample::EventView`]; pure) and the loop's end of the queue
//! ([`publish::Publisher`]: a bounded, drop-oldest, non-blocking push). The live monitor
//! (`crate::monitor`) reads them; the flight imports nothing of it.

pub mod publish;
pub mod sample;
