//! The `cavenav` application: the command line ([`cli`]) and teleop's window ([`window`]),
//! thin on top of the library crates (`cavenav_runs` for every run).

pub mod cli;
pub mod window;
