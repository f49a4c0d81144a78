//! Exit codes of the `planedepth` binary (a contract, docs/ci.md): 0 success, 1 error,
//! 2 usage error, 3 a regression gate failed (`eval --baseline-metrics`). Commands return
//! [`Usage`] or [`Regressed`] inside their `anyhow::Error` and `main` maps them with [`code`].

use std::fmt;

/// Exit code of a usage error (bad flag value), as clap uses for its own.
pub const USAGE: u8 = 2;
/// Exit code when the regression gate finds a metric worse than its allowance.
pub const REGRESSION: u8 = 3;

/// A usage error found after parsing (e.g. an unknown metric in `--max-regress`).
#[derive(Debug)]
pub struct Usage(pub String);

impl fmt::Display for Usage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// The regression gate failed: `regressed` of `gated` metrics are worse than allowed.
#[derive(Debug)]
pub struct Regressed {
    /// Metrics out of their allowance, by name.
    pub regressed: Vec<String>,
    /// Number of gated metrics.
    pub gated: usize,
}

impl fmt::Display for Regressed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "regression: {} of {} gated metrics worse than allowed ({})",
            self.regressed.len(),
            self.gated,
            self.regressed.join(", ")
        )
    }
}

impl std::error::Error for Regressed {}

/// The exit code for `err`: [`REGRESSION`], [`USAGE`] or 1.
pub fn code(err: &anyhow::Error) -> u8 {
    if err.chain().any(|e| e.downcast_ref::<Regressed>().is_some()) {
        REGRESSION
    } else if err.chain().any(|e| e.downcast_ref::<Usage>().is_some()) {
        USAGE
    } else {
        1
    }
}

/// `Err(Usage(msg))` as an `anyhow::Error`.
pub fn usage<T>(msg: impl Into<String>) -> anyhow::Result<T> {
    Err(Usage(msg.into()).into())
}
