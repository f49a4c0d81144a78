//! ONNX Runtime through `ort` (load-dynamic): finding the shared library, one environment
//! per process, and a small session wrapper for the PlaneDepth network (inputs `image`,
//! `grid`; outputs `logits`, `sigma`, `residual`, see `planedepth_train.export`).
//!
//! The library is resolved in this order: `--ort-lib`, `ORT_DYLIB_PATH`, the repository's
//! `.venv` onnxruntime wheel, then `python3 -c 'import onnxruntime'`. `ort` panics when asked
//! to run without a loadable library, so nothing touches `ort` before [`environment`] succeeds.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context, Result};
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::{DynValue, Tensor};

use crate::model_meta::ModelMeta;

static ENV: OnceLock<ort::environment::Environment> = OnceLock::new();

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
    let check = |p: PathBuf, source: &'static str| -> Result<OrtLibrary> {
        if !p.is_file() {
            bail!(
                "ONNX Runtime library {} (from {source}) does not exist or is not a file",
                p.display()
            );
        }
        Ok(OrtLibrary { path: p, source })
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
    bail!(
        "cannot find the ONNX Runtime library: pass --ort-lib PATH or set ORT_DYLIB_PATH to \
         libonnxruntime.so (1.22 or newer), or install it with `pip install onnxruntime` \
         (bash scripts/setup.sh puts it in .venv/)"
    )
}

/// Loads the library (once per process) and returns the `ort` environment.
pub fn environment(flag: Option<&Path>) -> Result<&'static ort::environment::Environment> {
    if let Some(env) = ENV.get() {
        return Ok(env);
    }
    let lib = resolve_library(flag)?;
    let builder = ort::init_from(&lib.path).map_err(|e| {
        anyhow!(
            "cannot load ONNX Runtime from {} (found via {}): {e}",
            lib.path.display(),
            lib.source
        )
    })?;
    let env = builder
        .with_name("planedepth")
        .build()
        .map_err(|e| anyhow!("cannot create the ONNX Runtime environment: {e}"))?;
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
        Err(e) => return format!("ONNX Runtime: not found ({e:#})"),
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
        Err(e) => format!("ONNX Runtime: cannot be loaded ({e:#})"),
    }
}

/// The three heads of one batch, C-ordered. `logits` and `sigma` stay in the tensors ONNX
/// Runtime wrote (its arena), shared by reference count: no copy of the 2 x B x N x H x W floats
/// per batch, and the arena's pages are reused from batch to batch.
#[derive(Debug)]
pub struct Heads {
    /// Batch size.
    pub batch: usize,
    /// Number of planes N.
    pub n_planes: usize,
    logits: DynValue,
    sigma: DynValue,
    /// Per-image plane-index offsets `[B][N]` in `(-0.5, 0.5)`.
    pub residual: Vec<f32>,
}

fn f32_data(v: &DynValue) -> &[f32] {
    // The type and shape were checked when the heads were built (`Network::run`).
    v.try_extract_tensor::<f32>().map(|(_, d)| d).unwrap_or(&[])
}

impl Heads {
    /// Raw logits `[B][N][H][W]` (mask not applied).
    pub fn logits(&self) -> &[f32] {
        f32_data(&self.logits)
    }

    /// Laplace scales `[B][N][H][W]` in `[0.01, 1]`.
    pub fn sigma(&self) -> &[f32] {
        f32_data(&self.sigma)
    }
}

/// ONNX Runtime session settings (`planedepth infer` measured them, see docs/performance.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionTuning {
    /// Intra-op threads (0 = ONNX Runtime's default: all cores).
    pub threads: usize,
    /// Whether idle intra-op threads spin (ONNX Runtime's default) or sleep at once. Off by
    /// default: the spinning threads take the cores the decode and writer threads need (and
    /// any other job's); measured 1.27 -> 1.57 images/s on a loaded 2-core machine.
    pub spinning: bool,
}

impl SessionTuning {
    /// `threads` intra-op threads; no spinning unless `PLANEDEPTH_ORT_SPINNING=1`.
    pub fn new(threads: usize) -> Self {
        let spinning = std::env::var("PLANEDEPTH_ORT_SPINNING").is_ok_and(|v| v == "1");
        SessionTuning { threads, spinning }
    }
}

/// An ONNX session of the exported PlaneDepth network.
pub struct Network {
    session: Session,
    /// Custom metadata (`metadata_props`) of the model file.
    pub metadata: HashMap<String, String>,
}

fn ort_err<R>(what: String) -> impl FnOnce(ort::Error<R>) -> anyhow::Error {
    move |e| anyhow!("{what}: {}", e.message())
}

impl Network {
    /// Opens `model` with `threads` intra-op threads (0 = ONNX Runtime's default).
    pub fn open(model: &Path, threads: usize, ort_lib: Option<&Path>) -> Result<Self> {
        Self::open_tuned(model, SessionTuning::new(threads), ort_lib)
    }

    /// Opens `model` with the given session settings: all graph optimisations, one inter-op
    /// thread (the graph is a chain: nothing to run in parallel), memory pattern and arena on.
    pub fn open_tuned(model: &Path, tuning: SessionTuning, ort_lib: Option<&Path>) -> Result<Self> {
        let threads = tuning.threads;
        planedepth_io::regular::open(model, planedepth_io::regular::MAX_MODEL_BYTES)
            .context("cannot open model")?;
        let env = environment(ort_lib)?;
        let what = format!("cannot open model {}", model.display());
        let mut b = Session::builder(env).map_err(ort_err(what.clone()))?;
        b = b
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(ort_err(what.clone()))?;
        b = b.with_inter_threads(1).map_err(ort_err(what.clone()))?;
        b = b.with_memory_pattern(true).map_err(ort_err(what.clone()))?;
        b = b
            .with_intra_op_spinning(tuning.spinning)
            .map_err(ort_err(what.clone()))?;
        if threads > 0 {
            b = b
                .with_intra_threads(threads)
                .map_err(ort_err(what.clone()))?;
        }
        let session = b.commit_from_file(model).map_err(ort_err(what.clone()))?;
        let mut metadata = HashMap::new();
        {
            let meta = session.metadata().map_err(ort_err(what.clone()))?;
            for key in meta.custom_keys().map_err(ort_err(what.clone()))? {
                if let Some(v) = meta.custom(&key) {
                    metadata.insert(key, v);
                }
            }
        }
        let net = Network { session, metadata };
        net.check_io()
            .with_context(|| format!("model {}", model.display()))?;
        Ok(net)
    }

    /// The shape the graph declares for the input or output `name` (`-1` for a dynamic
    /// dimension; empty when there is no such tensor).
    pub fn declared_shape(&self, name: &str) -> Vec<i64> {
        let inputs = self.session.inputs().iter();
        inputs
            .chain(self.session.outputs().iter())
            .find(|o| o.name() == name)
            .and_then(|o| o.dtype().tensor_shape())
            .map(|s| s.to_vec())
            .unwrap_or_default()
    }

    /// The model's PlaneDepth metadata, bounded and checked against the graph's declared
    /// shapes ([`ModelMeta::check_graph`]); errors name the model `what`.
    pub fn meta(&self, what: &str) -> Result<ModelMeta> {
        let meta = ModelMeta::parse(&self.metadata, what)?;
        meta.check_graph(
            &self.declared_shape("image"),
            &self.declared_shape("logits"),
            &self.declared_shape("residual"),
            what,
        )?;
        Ok(meta)
    }

    fn check_io(&self) -> Result<()> {
        let ins: Vec<&str> = self.session.inputs().iter().map(|o| o.name()).collect();
        let outs: Vec<&str> = self.session.outputs().iter().map(|o| o.name()).collect();
        for want in ["image", "grid"] {
            if !ins.contains(&want) {
                bail!("is not a PlaneDepth export: no input `{want}` (inputs: {ins:?})");
            }
        }
        for want in ["logits", "sigma", "residual"] {
            if !outs.contains(&want) {
                bail!("is not a PlaneDepth export: no output `{want}` (outputs: {outs:?})");
            }
        }
        Ok(())
    }

    /// Runs one batch: `image` `[B][3][H][W]` in `[0,1]`, `grid` `[B][2][H][W]`.
    pub fn run(
        &mut self,
        batch: usize,
        height: usize,
        width: usize,
        image: Vec<f32>,
        grid: Vec<f32>,
    ) -> Result<Heads> {
        let image = Tensor::from_array(([batch, 3, height, width], image))
            .map_err(ort_err("image tensor".into()))?;
        let grid = Tensor::from_array(([batch, 2, height, width], grid))
            .map_err(ort_err("grid tensor".into()))?;
        let mut outputs = self
            .session
            .run(ort::inputs!["image" => image, "grid" => grid])
            .map_err(ort_err("running the network".into()))?;
        let mut take = |name: &str| -> Result<(Vec<usize>, DynValue)> {
            let v = outputs
                .remove(name)
                .ok_or_else(|| anyhow!("network gave no `{name}`"))?;
            let (shape, _) = v
                .try_extract_tensor::<f32>()
                .map_err(ort_err(format!("output `{name}`")))?;
            let shape = shape.iter().map(|&d| d.max(0) as usize).collect();
            Ok((shape, v))
        };
        let (ls, logits) = take("logits")?;
        let (ss, sigma) = take("sigma")?;
        let (rs, residual) = take("residual")?;
        let n = rs.get(1).copied().unwrap_or(0);
        if ls != [batch, n, height, width] || ss != ls || rs != [batch, n] {
            bail!("network output shapes logits {ls:?}, sigma {ss:?}, residual {rs:?} do not agree with batch {batch} at {width}x{height}");
        }
        Ok(Heads {
            batch,
            n_planes: n,
            logits,
            sigma,
            residual: f32_data(&residual).to_vec(),
        })
    }
}

/// The worker-thread count for `--threads` (default: the available parallelism, at least 1),
/// with rayon's global pool configured to it (only the first call in a process configures
/// the global pool; later calls keep it).
pub fn init_threads(requested: Option<usize>) -> usize {
    let threads = requested
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global();
    threads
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
