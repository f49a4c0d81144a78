//! `planedepth completions SHELL` and `planedepth man [SUBCOMMAND]`: shell completions and
//! roff man pages (the top page and one per subcommand) generated from the clap definitions,
//! so they always list the flags this build has.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::CommandFactory;

use crate::cli::shell::{CompletionsArgs, ManArgs};

/// Writes the completion script for `args.shell` to stdout.
pub fn completions(args: CompletionsArgs) -> Result<()> {
    let mut cmd = crate::cli::Cli::command();
    let mut out = Vec::new();
    clap_complete::generate(args.shell, &mut cmd, "planedepth", &mut out);
    crate::stdout::print(&out).context("cannot write the completion script to stdout")
}

/// Every man page: the top page `planedepth(1)` first, then `planedepth-NAME(1)` for each
/// subcommand, as (file name, roff text).
pub fn man_pages() -> Result<Vec<(String, Vec<u8>)>> {
    let mut top = crate::cli::Cli::command().disable_help_subcommand(true);
    top.build();
    let mut pages = Vec::new();
    let mut render = |cmd: clap::Command| -> Result<()> {
        let man =
            clap_mangen::Man::new(cmd).source(format!("planedepth {}", env!("CARGO_PKG_VERSION")));
        let mut out = Vec::new();
        man.render(&mut out)
            .with_context(|| format!("cannot render the man page {}", man.get_filename()))?;
        pages.push((man.get_filename(), out));
        Ok(())
    };
    let subs: Vec<clap::Command> = top.get_subcommands().cloned().collect();
    render(top)?;
    for sub in subs {
        render(sub)?;
    }
    Ok(pages)
}

/// The roff text of one page: the top page, or `planedepth-SUBCOMMAND(1)`.
pub fn man_page(subcommand: Option<&str>) -> Result<Vec<u8>> {
    let want = match subcommand {
        None => "planedepth.1".to_string(),
        Some(name) => format!("planedepth-{name}.1"),
    };
    man_pages()?
        .into_iter()
        .find(|(file, _)| *file == want)
        .map(|(_, text)| text)
        .with_context(|| format!("no man page {want}"))
}

/// `planedepth man`: one page to stdout, or with `--out DIR` every page into `DIR`.
pub fn man(args: ManArgs) -> Result<()> {
    match &args.out {
        None => {
            let page = man_page(args.subcommand.as_deref())?;
            crate::stdout::print(&page).context("cannot write the man page to stdout")
        }
        Some(dir) => {
            let written = write_pages(dir, args.overwrite)?;
            if !crate::warn::quiet() {
                crate::errln!("wrote {} man pages into {}", written.len(), dir.display());
            }
            Ok(())
        }
    }
}

/// Writes every page into `dir` (created if missing), all or none: an existing page is an
/// error naming it unless `overwrite`.
fn write_pages(dir: &Path, overwrite: bool) -> Result<Vec<PathBuf>> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("--out {} exists and is not a folder", dir.display());
    }
    let pages = man_pages()?;
    let paths: Vec<PathBuf> = pages.iter().map(|(f, _)| dir.join(f)).collect();
    if !overwrite {
        if let Some(p) = paths.iter().find(|p| p.symlink_metadata().is_ok()) {
            anyhow::bail!(
                "{} already exists: pass --overwrite to replace the man pages in {}",
                p.display(),
                dir.display()
            );
        }
    }
    let mut staged = crate::atomic::Staged::default();
    for ((_, text), path) in pages.iter().zip(&paths) {
        staged.add(path, |w| {
            use std::io::Write;
            w.write_all(text).map_err(Into::into)
        })?;
    }
    staged.commit()?;
    Ok(paths)
}
