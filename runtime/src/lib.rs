//! Run-time side of tfa: the real-time loop, filters, safety, robot and
//! sensor drivers and the simulator. Filled in by later issues.
