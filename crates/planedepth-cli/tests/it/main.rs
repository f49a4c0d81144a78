//! The CLI's integration tests, one binary (each module a former test file).

mod decode;
mod eval_cli;
mod eval_gate_cli;
mod eval_ground_cli;
mod export_gt_cli;
mod hardening_a;
mod infer_cli;
mod infer_run_cli;
mod library_parity;
mod pictures;
mod planes_cli;
mod safety_cli;
mod shell_cli;
mod video_out;
