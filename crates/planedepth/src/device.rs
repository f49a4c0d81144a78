//! Execution devices (`cpu`, `cuda[:N]`, `tensorrt[:N]`, `auto`) and the checks that make a
//! GPU request fail loudly: ONNX Runtime falls back to the CPU without a word when a provider
//! fails to register, so before a GPU provider is registered (with `error_on_failure`) this
//! module checks, in order, that the loaded runtime offers it (not a CPU-only build), that the
//! provider library sits beside the runtime, that the CUDA/cuDNN/TensorRT libraries the
//! provider needs are found (of the major version it was built for), and that an NVIDIA
//! driver is present; then it preloads the libraries of the `nvidia-*` wheels, so no
//! `LD_LIBRARY_PATH` is needed. `auto` picks CUDA when all checks
//! pass, else the CPU, and says why.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use ort::ep::ExecutionProvider;

use crate::runtime::OrtLibrary;

/// Where the network runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Device {
    /// ONNX Runtime's CPU execution provider.
    #[default]
    Cpu,
    /// The CUDA execution provider on GPU `N`.
    Cuda(u32),
    /// The TensorRT execution provider on GPU `N` (CUDA for the nodes TensorRT leaves).
    TensorRt(u32),
    /// CUDA on GPU 0 when it can be used, else the CPU.
    Auto,
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Device::Cpu => write!(f, "cpu"),
            Device::Cuda(n) => write!(f, "cuda:{n}"),
            Device::TensorRt(n) => write!(f, "tensorrt:{n}"),
            Device::Auto => write!(f, "auto"),
        }
    }
}

impl FromStr for Device {
    type Err = String;

    /// `cpu`, `cuda`, `cuda:N`, `tensorrt`, `tensorrt:N`, `auto` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim().to_ascii_lowercase();
        let (name, index) = match s.split_once(':') {
            Some((n, i)) => {
                let i: u32 = i
                    .parse()
                    .map_err(|_| format!("GPU index {i:?} is not a whole number"))?;
                (n.to_string(), Some(i))
            }
            None => (s.clone(), None),
        };
        match (name.as_str(), index) {
            ("cpu", None) => Ok(Device::Cpu),
            ("auto", None) => Ok(Device::Auto),
            ("cuda", i) => Ok(Device::Cuda(i.unwrap_or(0))),
            ("tensorrt", i) => Ok(Device::TensorRt(i.unwrap_or(0))),
            ("cpu" | "auto", Some(_)) => Err(format!("{name} takes no GPU index")),
            _ => Err(format!(
                "unknown device {s:?}: expected cpu, cuda[:N], tensorrt[:N] or auto"
            )),
        }
    }
}

/// The device a session uses, and for `auto` why it is the CPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceChoice {
    /// The device in use (never [`Device::Auto`]).
    pub device: Device,
    /// Why `auto` chose the CPU (the failed check), when it did.
    pub note: Option<String>,
}

/// The execution providers the loaded runtime offers, among those this build can register.
pub fn providers_offered() -> Vec<&'static str> {
    let mut v = vec!["CPUExecutionProvider"];
    if ort::ep::CUDA::is_available().unwrap_or(false) {
        v.push("CUDAExecutionProvider");
    }
    if ort::ep::TensorRT::is_available().unwrap_or(false) {
        v.push("TensorrtExecutionProvider");
    }
    v
}

/// Whether an NVIDIA kernel driver is present.
fn driver_present() -> bool {
    Path::new("/proc/driver/nvidia/version").exists()
        || library_dirs(None)
            .iter()
            .any(|d| d.join("libcuda.so.1").exists())
}

/// The directories searched for CUDA libraries: the `nvidia-*` wheels of the runtime's
/// `site-packages` (when `site` is given), `LD_LIBRARY_PATH`, then the usual system places.
fn library_dirs(site: Option<&Path>) -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(site) = site {
        dirs.extend(wheel_dirs(site));
    }
    if let Some(v) = std::env::var_os("LD_LIBRARY_PATH") {
        dirs.extend(std::env::split_paths(&v));
    }
    for d in [
        "/usr/local/cuda/lib64",
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
        "/lib/x86_64-linux-gnu",
    ] {
        dirs.push(PathBuf::from(d));
    }
    dirs
}

/// The `lib` folders of the `nvidia-*` wheels: `site/nvidia/*/lib` (CUDA 12 wheels) and
/// `site/nvidia/*/*/lib` (CUDA 13 wheels), sorted.
fn wheel_dirs(site: &Path) -> Vec<PathBuf> {
    let children = |d: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(d)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect()
    };
    let mut v = Vec::new();
    for a in children(&site.join("nvidia")) {
        if a.join("lib").is_dir() {
            v.push(a.join("lib"));
        }
        for b in children(&a) {
            if b.join("lib").is_dir() {
                v.push(b.join("lib"));
            }
        }
    }
    v.sort();
    v
}

/// The `DT_NEEDED` entries of a 64-bit little-endian ELF shared library (the libraries the
/// dynamic loader will look for), read from its program headers and dynamic section.
pub fn needed_libraries(path: &Path) -> Result<Vec<String>, String> {
    use std::os::unix::fs::FileExt;
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let read = |off: u64, len: usize| -> Result<Vec<u8>, String> {
        let mut buf = vec![0u8; len];
        f.read_exact_at(&mut buf, off)
            .map_err(|e| format!("truncated ELF file ({e})"))?;
        Ok(buf)
    };
    let u16_at = |b: &[u8], i: usize| u16::from_le_bytes([b[i], b[i + 1]]) as usize;
    let u64_at = |b: &[u8], i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i..i + 8]);
        u64::from_le_bytes(a)
    };
    let head = read(0, 64)?;
    if &head[..4] != b"\x7fELF" || head[4] != 2 || head[5] != 1 {
        return Err("not a 64-bit little-endian ELF file".into());
    }
    let (phoff, phentsize, phnum) = (
        u64_at(&head, 0x20),
        u16_at(&head, 0x36),
        u16_at(&head, 0x38),
    );
    if phentsize < 56 || phnum > 4096 {
        return Err("bad ELF program headers".into());
    }
    let ph = read(phoff, phentsize * phnum)?;
    let mut loads = Vec::new();
    let mut dynamic = None;
    for i in 0..phnum {
        let h = &ph[i * phentsize..(i + 1) * phentsize];
        let kind = u32::from_le_bytes([h[0], h[1], h[2], h[3]]);
        let (offset, vaddr, filesz) = (u64_at(h, 8), u64_at(h, 16), u64_at(h, 32));
        match kind {
            1 => loads.push((vaddr, offset, filesz)),
            2 => dynamic = Some((offset, filesz)),
            _ => {}
        }
    }
    let (dyn_off, dyn_size) = dynamic.ok_or("no dynamic section")?;
    if dyn_size > 1 << 20 {
        return Err("dynamic section too large".into());
    }
    let d = read(dyn_off, dyn_size as usize)?;
    let (mut needed, mut strtab) = (Vec::new(), None);
    for e in d.chunks_exact(16) {
        match (u64_at(e, 0), u64_at(e, 8)) {
            (0, _) => break,
            (1, v) => needed.push(v),
            (5, v) => strtab = Some(v),
            _ => {}
        }
    }
    let strtab = strtab.ok_or("no string table")?;
    let str_off = loads
        .iter()
        .find(|(va, _, sz)| (*va..va + sz).contains(&strtab))
        .map(|(va, off, _)| strtab - va + off)
        .ok_or("string table outside the loaded segments")?;
    needed
        .iter()
        .map(|&n| {
            let raw = read(str_off + n, 256).or_else(|_| read(str_off + n, 64))?;
            let end = raw.iter().position(|&c| c == 0).unwrap_or(raw.len());
            Ok(String::from_utf8_lossy(&raw[..end]).into_owned())
        })
        .collect()
}

/// Whether a needed library is one this module checks (CUDA, cuDNN, TensorRT), rather than
/// the C library or the driver (`libcuda.so.1`, checked as the driver).
fn is_gpu_library(name: &str) -> bool {
    const STEMS: [&str; 10] = [
        "libcudart.",
        "libcublas.",
        "libcublasLt.",
        "libcudnn.",
        "libcufft.",
        "libcurand.",
        "libnvrtc.",
        "libnvinfer.",
        "libnvinfer_plugin.",
        "libnvonnxparser.",
    ];
    STEMS.iter().any(|s| name.starts_with(s))
}

/// Where `name` is, in `dirs`; otherwise the names of the same stem that are there (another
/// major version).
fn find_library(name: &str, dirs: &[PathBuf]) -> Result<PathBuf, Vec<String>> {
    if let Some(p) = dirs.iter().map(|d| d.join(name)).find(|p| p.exists()) {
        return Ok(p);
    }
    let stem = name.split(".so.").next().unwrap_or(name);
    let mut others: Vec<String> = dirs
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("{stem}.so.")) && n != name)
        .collect();
    others.sort();
    others.dedup();
    Err(others)
}

/// The checks for a GPU provider (see the module docs); on success the libraries of the
/// `nvidia-*` wheels have been preloaded.
pub(crate) fn check_gpu(device: Device, lib: &OrtLibrary) -> Result<(), String> {
    let (provider, file) = match device {
        Device::TensorRt(_) => (
            "TensorrtExecutionProvider",
            "libonnxruntime_providers_tensorrt.so",
        ),
        _ => ("CUDAExecutionProvider", "libonnxruntime_providers_cuda.so"),
    };
    let offered = providers_offered();
    if !offered.contains(&provider) {
        return Err(format!(
            "the ONNX Runtime loaded from {} (found via {}) is a CPU-only build: it offers {}, not {provider}. Install the GPU runtime into .venv with `bash scripts/setup-gpu.sh` (onnxruntime-gpu and the nvidia-* CUDA wheels)",
            lib.path.display(),
            lib.source,
            offered.join(", ")
        ));
    }
    let capi = lib.path.parent().unwrap_or(Path::new("."));
    let provider_lib = capi.join(file);
    if !provider_lib.is_file() {
        return Err(format!(
            "the provider library {} is missing: reinstall onnxruntime-gpu with `bash scripts/setup-gpu.sh`",
            provider_lib.display()
        ));
    }
    let mut needed: Vec<String> = needed_libraries(&provider_lib)
        .map_err(|e| format!("cannot read {}: {e}", provider_lib.display()))?
        .into_iter()
        .filter(|n| is_gpu_library(n))
        .collect();
    // The CUDA provider opens cuDNN at run time (not a link-time dependency): ONNX Runtime
    // 1.19 and newer need cuDNN 9.
    if !needed.iter().any(|n| n.starts_with("libcudnn.")) {
        needed.push("libcudnn.so.9".into());
    }
    let site = capi.parent().and_then(Path::parent);
    let dirs = library_dirs(site);
    let mut to_preload = Vec::new();
    for name in needed {
        match find_library(&name, &dirs) {
            Ok(p) => to_preload.push(p),
            Err(others) if !others.is_empty() => {
                return Err(format!(
                    "{} needs {name}, but only {} is installed (a CUDA major-version mismatch): install the wheels of the CUDA major onnxruntime-gpu was built for (bash scripts/setup-gpu.sh)",
                    provider_lib.display(),
                    others.join(", ")
                ))
            }
            Err(_) => {
                return Err(format!(
                    "{} needs {name}, which was not found in the nvidia-* wheels nor on LD_LIBRARY_PATH or the system library folders: install it with `bash scripts/setup-gpu.sh`",
                    provider_lib.display()
                ))
            }
        }
    }
    if !driver_present() {
        return Err("no NVIDIA driver: /proc/driver/nvidia/version is missing and no libcuda.so.1 was found (this machine has no NVIDIA GPU, or its driver is not installed)".into());
    }
    let in_wheels = |p: &Path| site.is_some_and(|s| p.starts_with(s));
    for p in to_preload.iter().filter(|p| in_wheels(p)) {
        let s = p.to_string_lossy().into_owned();
        ort::util::preload_dylib(s.as_str())
            .map_err(|e| format!("cannot load {}: {e}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_names_parse_and_print() {
        assert_eq!("cpu".parse::<Device>(), Ok(Device::Cpu));
        assert_eq!("CUDA".parse::<Device>(), Ok(Device::Cuda(0)));
        assert_eq!("cuda:1".parse::<Device>(), Ok(Device::Cuda(1)));
        assert_eq!("tensorrt:2".parse::<Device>(), Ok(Device::TensorRt(2)));
        assert_eq!("auto".parse::<Device>(), Ok(Device::Auto));
        assert!("cuda:x"
            .parse::<Device>()
            .unwrap_err()
            .contains("not a whole number"));
        assert!("tpu"
            .parse::<Device>()
            .unwrap_err()
            .contains("unknown device"));
        assert!("cpu:0"
            .parse::<Device>()
            .unwrap_err()
            .contains("no GPU index"));
        assert_eq!(Device::TensorRt(3).to_string(), "tensorrt:3");
    }

    #[test]
    fn needed_libraries_of_a_real_elf_file() {
        // this test binary links the C library
        let exe = std::env::current_exe().unwrap();
        let needed = needed_libraries(&exe).unwrap();
        assert!(
            needed.iter().any(|n| n.starts_with("libc.so")),
            "{needed:?}"
        );
        assert!(needed_libraries(Path::new("/proc/self/status")).is_err());
        assert!(is_gpu_library("libcudart.so.13") && is_gpu_library("libcudnn.so.9"));
        assert!(!is_gpu_library("libcuda.so.1") && !is_gpu_library("libc.so.6"));
    }

    #[test]
    fn a_missing_library_names_the_other_majors() {
        let dir = std::env::temp_dir().join(format!("pd-device-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("libcudart.so.13"), b"").unwrap();
        let dirs = vec![dir.clone()];
        assert_eq!(
            find_library("libcudart.so.12", &dirs),
            Err(vec!["libcudart.so.13".to_string()])
        );
        assert_eq!(
            find_library("libcudart.so.13", &dirs),
            Ok(dir.join("libcudart.so.13"))
        );
        assert_eq!(find_library("libcudnn.so.9", &dirs), Err(vec![]));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
