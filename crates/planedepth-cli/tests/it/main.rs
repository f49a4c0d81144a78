//! The CLI's integration tests, one binary (each module a former test file).

mod camera_cli;
mod decode;
mod eval_cli;
mod eval_gate_cli;
mod eval_ground_cli;
mod export_gt_cli;
mod hardening_a;
mod infer_cli;
mod infer_run_cli;
mod library_parity;
mod messages_cli;
mod photos_cli;
mod picture_sizes;
mod pictures;
mod planes_cli;
mod safety_cli;
mod same_stem_cli;
mod shell_cli;
mod video_in;
mod video_out;
