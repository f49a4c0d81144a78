//! The output files of `planedepth infer`: which kinds a run writes and where (the formats
//! themselves are [`crate::render`]'s).

use std::path::{Path, PathBuf};

pub use crate::render::OutputKind;

/// The `--outputs` kinds in their fixed order, each once.
pub fn normalise(kinds: &[OutputKind]) -> Vec<OutputKind> {
    let mut out = kinds.to_vec();
    out.sort();
    out.dedup();
    out
}

/// The path of output `kind` for the relative stem `rel_stem` under `out_dir`.
pub fn output_path(out_dir: &Path, rel_stem: &Path, kind: OutputKind) -> PathBuf {
    let mut name = rel_stem.file_name().unwrap_or_default().to_os_string();
    name.push(kind.suffix());
    out_dir.join(rel_stem).with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_paths() {
        use OutputKind::{DepthNpy, Ground};
        assert_eq!(
            normalise(&[Ground, DepthNpy, Ground]),
            vec![DepthNpy, Ground]
        );
        let names: Vec<String> = <OutputKind as clap::ValueEnum>::value_variants()
            .iter()
            .filter_map(clap::ValueEnum::to_possible_value)
            .map(|v| v.get_name().to_string())
            .collect();
        let want = "depth-npy depth-png disp-npy color ground confidence ply bev panel \
                    color-video ground-video panel-video";
        assert_eq!(names.join(" "), want);
        let p = output_path(Path::new("out"), Path::new("a/b/0001"), OutputKind::Ply);
        assert_eq!(p, PathBuf::from("out/a/b/0001.ply"));
        let p = output_path(Path::new("out"), Path::new("x"), OutputKind::DepthPng);
        assert_eq!(p, PathBuf::from("out/x_depth.png"));
        let p = output_path(Path::new("out"), Path::new("d/seq"), OutputKind::PanelVideo);
        assert_eq!(p, PathBuf::from("out/d/seq_panel.mp4"));
        assert!(OutputKind::ColorVideo.is_video() && !OutputKind::Color.is_video());
    }
}
