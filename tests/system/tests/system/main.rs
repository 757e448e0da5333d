//! Tests across crates, in one binary (one link instead of seven: CI builds from an empty
//! cache on two cores): plans replayed in the simulator, and whole runs of `orl run` through
//! every process. Each test holds one of [`support::lanes`] (two unless set), so no more whole
//! runs than that share the machine.

mod support;

mod orl_bench;
mod orl_calibrate;
mod orl_hil;
mod orl_run_cli;
mod orl_run_faults;
mod orl_run_pick_place;
mod orl_run_retrieve;
mod pick_place_replay;
