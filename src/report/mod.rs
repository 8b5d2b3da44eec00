//! What the engine reports about sets of runs: the extreme-case suite ([`check`]), the
//! work-precision ladders ([`converge`]), the benchmarks ([`bench`]), the independence of the
//! lift-off time from the pulley size ([`lift_off`]), and the comparison with the exact
//! pre-lift-off solution ([`verify`]).

pub mod bench;
pub mod check;
pub mod converge;
pub mod gpu_check;
pub mod lift_off;
pub mod store_bench;
pub mod verify;
