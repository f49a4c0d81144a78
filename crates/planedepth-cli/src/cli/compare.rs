//! The flags of `planedepth compare`.

use std::path::PathBuf;

/// Most bootstrap resamples `--resamples` takes: 10⁶ resamples (8 MB of means) pin an
/// interval's ends far below the printed precision; more only costs time.
pub const MAX_RESAMPLES: u32 = 1_000_000;

/// Arguments of `planedepth compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// `eval --json` outputs; the first is the reference the others are compared with.
    #[arg(required = true, num_args = 2.., value_name = "RUN.json")]
    pub runs: Vec<PathBuf>,
    /// The runs' `eval --per-image` CSVs, one per JSON in the same order: adds the paired
    /// bootstrap intervals of the change of abs_rel and a1.
    #[arg(long, num_args = 1.., value_name = "RUN.csv")]
    pub per_image: Vec<PathBuf>,
    /// Print the table as markdown.
    #[arg(long)]
    pub markdown: bool,
    /// Also write the markdown block to FILE (for a CI job summary).
    #[arg(long, value_name = "FILE")]
    pub summary_md: Option<PathBuf>,
    /// Bootstrap resamples (1 to 1,000,000: each costs one pass over the images).
    #[arg(long, default_value_t = 10_000,
          value_parser = clap::value_parser!(u32).range(1..=MAX_RESAMPLES as i64))]
    pub resamples: u32,
    /// Seed of the bootstrap's generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Coverage of the intervals.
    #[arg(long, default_value_t = 0.95)]
    pub level: f64,
}
