//! The real-time side of the daemon: the clock, the loop's periodic schedule, and the hand loop that
//! runs every finger's controller — none of which allocates, logs, blocks or touches iceoryx2.

pub mod clock;
pub mod hand_loop;
pub mod schedule;
pub mod stall_watch;
pub mod thread;
pub mod truth;
