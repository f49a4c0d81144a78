//! One module per subcommand: its clap arguments and its run logic.

pub mod compare;
pub mod eval;
pub mod export_gt;
pub mod infer;
pub mod info;
pub mod planes;
pub mod shell;
