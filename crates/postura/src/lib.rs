//! The `postura` command-line program: a thin layer of argument parsing over the posture
//! library (`postura-posture`), the benchmarks (`postura-bench`), the robot layer
//! (`postura-robot`) and the AMPL interface (`postura-nl`).

pub mod cli;
