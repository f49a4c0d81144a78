//! ONNX Runtime through `ort` (load-dynamic): finding the shared library, one environment
//! per process, and the session options ([`RuntimeOptions`]).
//!
//! The library is resolved in this order: [`RuntimeOptions::ort_lib`], `ORT_DYLIB_PATH`,
//! the repository's `.venv` onnxruntime wheel, then `python3 -c 'import onnxruntime'`. `ort`
//! panics when asked to run without a loadable library, so nothing touches `ort` before
//! [`environment`] succeeds.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::error::{Error, Result};

pub use crate::device::Device;

static ENV: OnceLock<ort::environment::Environment> = OnceLock::new();
static LOADED: OnceLock<OrtLibrary> = OnceLock::new();

/// The ONNX Runtime library this process loaded (after the first [`environment`]).
pub fn loaded_library() -> Option<&'static OrtLibrary> {
    LOADED.get()
}

/// How the ONNX Runtime session is set up (`planedepth infer` measured these defaults, see
/// docs/performance.md).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuntimeOptions {
    /// Intra-op threads (0 = ONNX Runtime's default: all cores).
    pub threads: usize,
    /// Inter-op threads (the graph is a chain: 1 is enough).
    pub inter_op_threads: usize,
    /// Whether idle intra-op threads spin (ONNX Runtime's default) or sleep at once. Off by
    /// default: the spinning threads take the cores the decode and writer threads need (and
    /// any other job's); measured 1.27 -> 1.57 images/s on a loaded 2-core machine.
    pub spinning: bool,
    /// The ONNX Runtime shared library (default: the search in the module docs).
    pub ort_lib: Option<PathBuf>,
    /// The execution device (`auto`: CUDA when it can be used, else the CPU).
    pub device: Device,
}

impl Default for RuntimeOptions {
    fn default() -> Self {
        RuntimeOptions::with_threads(0)
    }
}

impl RuntimeOptions {
    /// `threads` intra-op threads, one inter-op thread, the CPU, the default library search;
    /// no spinning unless the environment sets `PLANEDEPTH_ORT_SPINNING=1`.
    pub fn with_threads(threads: usize) -> Self {
        let spinning = std::env::var("PLANEDEPTH_ORT_SPINNING").is_ok_and(|v| v == "1");
        RuntimeOptions {
            threads,
            inter_op_threads: 1,
            spinning,
            ort_lib: None,
            device: Device::Cpu,
        }
    }
}

/// Where the ONNX Runtime library was found, and how.
#[derive(Debug, Clone)]
pub struct OrtLibrary {
    /// The library file.
    pub path: PathBuf,
    /// Which rule found it (`--ort-lib`, `ORT_DYLIB_PATH`, `.venv`, `python3`).
    pub source: &'static str,
}

/// Candidate repository roots, searched in order for `.venv/` (ONNX Runtime) and `models/`
/// (the bundled model): the current directory and its parents, the directories up to four
/// levels above the executable (`target/release/planedepth`), and the build-time workspace.
pub fn repo_roots() -> Vec<PathBuf> {
    let mut roots = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        roots.extend(cwd.ancestors().map(Path::to_path_buf));
    }
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).take(4).map(Path::to_path_buf));
    }
    roots.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    roots
}

/// File name of the bundled default model under `models/`.
pub const DEFAULT_MODEL: &str = "planedepth-tiny-synth.onnx";

/// The model used when none is named: `$PLANEDEPTH_MODEL`, then `models/` under the first of
/// [`repo_roots`] that has it (the same roots as the ONNX Runtime search, so the model is
/// also found from a sub-directory of the repository). `None` when neither exists.
pub fn default_model() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("PLANEDEPTH_MODEL").filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(p));
    }
    repo_roots()
        .iter()
        .map(|r| r.join("models").join(DEFAULT_MODEL))
        .find(|p| p.is_file())
}

/// The `libonnxruntime.so*` (or `.dylib`/`.dll`) inside an installed `onnxruntime` package.
fn lib_in_package(pkg: &Path) -> Option<PathBuf> {
    let capi = pkg.join("capi");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&capi)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            (n.starts_with("libonnxruntime.so")
                || n.starts_with("libonnxruntime.") && n.ends_with(".dylib")
                || n == "onnxruntime.dll")
                && !n.contains("providers")
        })
        .collect();
    found.sort();
    found.pop()
}

fn lib_in_venv(root: &Path) -> Option<PathBuf> {
    let lib = root.join(".venv").join("lib");
    let mut pys: Vec<PathBuf> = std::fs::read_dir(lib)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    pys.sort();
    pys.iter()
        .rev()
        .find_map(|py| lib_in_package(&py.join("site-packages").join("onnxruntime")))
}

fn lib_from_python() -> Option<PathBuf> {
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))",
        ])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let dir = String::from_utf8_lossy(&out.stdout).trim().to_string();
    lib_in_package(Path::new(&dir))
}

/// Resolves the ONNX Runtime shared library (see the module docs for the order).
pub fn resolve_library(flag: Option<&Path>) -> Result<OrtLibrary> {
    let check = |p: PathBuf, rule: &'static str| -> Result<OrtLibrary> {
        if !p.is_file() {
            return Err(Error::RuntimeNotFile { path: p, rule });
        }
        Ok(OrtLibrary {
            path: p,
            source: rule,
        })
    };
    if let Some(p) = flag {
        return check(p.to_path_buf(), "--ort-lib");
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|v| !v.is_empty()) {
        return check(PathBuf::from(p), "ORT_DYLIB_PATH");
    }
    if let Some(p) = repo_roots().iter().find_map(|r| lib_in_venv(r)) {
        return Ok(OrtLibrary {
            path: p,
            source: ".venv",
        });
    }
    if let Some(p) = lib_from_python() {
        return Ok(OrtLibrary {
            path: p,
            source: "python3",
        });
    }
    Err(Error::RuntimeMissing)
}

/// Loads the library (once per process) and returns the `ort` environment.
pub fn environment(flag: Option<&Path>) -> Result<&'static ort::environment::Environment> {
    if let Some(env) = ENV.get() {
        return Ok(env);
    }
    let lib = resolve_library(flag)?;
    let builder = ort::init_from(&lib.path).map_err(|e| Error::RuntimeLoad {
        path: lib.path.clone(),
        rule: lib.source,
        message: e.to_string(),
    })?;
    let env = builder
        .with_name("planedepth")
        .build()
        .map_err(|e| Error::RuntimeEnvironment {
            message: e.to_string(),
        })?;
    let _ = LOADED.set(lib);
    Ok(ENV.get_or_init(|| env))
}

/// The ONNX Runtime release in `ort::info()`'s build string (`git-branch=rel-1.32.0, ...`),
/// if it names one.
pub fn version_from_build_info(info: &str) -> Option<String> {
    info.split(',')
        .find_map(|part| part.trim().split("git-branch=rel-").nth(1))
        .map(|v| v.trim().to_string())
}

/// The version in a library's file name: `libonnxruntime.so.1.32.0`,
/// `libonnxruntime.1.32.0.dylib` (after following symlinks).
pub fn version_from_file_name(path: &Path) -> Option<String> {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let name = real.file_name()?.to_string_lossy().into_owned();
    let rest = name.strip_prefix("libonnxruntime.")?;
    let rest = rest.strip_prefix("so.").unwrap_or(rest);
    let rest = rest.strip_suffix(".dylib").unwrap_or(rest);
    let ok = !rest.is_empty()
        && rest
            .split('.')
            .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_digit()));
    ok.then(|| rest.to_string())
}

/// One line for `planedepth --version`: the ONNX Runtime version in use and where it was
/// found, or why it cannot be loaded (never an error: `--version` always answers).
pub fn describe_runtime(flag: Option<&Path>) -> String {
    let lib = match resolve_library(flag) {
        Ok(lib) => lib,
        Err(e) => return format!("ONNX Runtime: not found ({e})"),
    };
    match environment(flag) {
        Ok(_) => {
            let version = version_from_build_info(ort::info())
                .or_else(|| version_from_file_name(&lib.path))
                .unwrap_or_else(|| "of unknown version".into());
            format!(
                "ONNX Runtime {version} ({}, found via {})",
                lib.path.display(),
                lib.source
            )
        }
        Err(e) => format!("ONNX Runtime: cannot be loaded ({e})"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn runtime_version_from_the_build_string() {
        let info = "ORT Build Info: git-branch=rel-1.32.0, git-commit-id=abc, build type=Release";
        assert_eq!(
            super::version_from_build_info(info).as_deref(),
            Some("1.32.0")
        );
        assert_eq!(super::version_from_build_info("git-branch=HEAD"), None);
        let name = |n: &str| super::version_from_file_name(std::path::Path::new(n));
        assert_eq!(
            name("/x/libonnxruntime.so.1.32.0").as_deref(),
            Some("1.32.0")
        );
        assert_eq!(
            name("libonnxruntime.1.22.1.dylib").as_deref(),
            Some("1.22.1")
        );
        assert_eq!(name("/x/libonnxruntime.so"), None);
    }

    #[test]
    fn repo_roots_start_at_the_current_directory_and_walk_up() {
        let roots = super::repo_roots();
        let cwd = std::env::current_dir().unwrap_or_default();
        assert_eq!(roots.first(), Some(&cwd));
        if let Some(parent) = cwd.parent() {
            assert!(roots.iter().any(|r| r == parent));
        }
    }
}
