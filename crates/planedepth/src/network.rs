//! The ONNX session of an exported PlaneDepth network (inputs `image`, `grid`; outputs
//! `logits`, `sigma`, `residual`, see `planedepth_train.export`) and the heads one batch
//! gives.

use std::collections::HashMap;
use std::path::Path;

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::{DynValue, Tensor};

use crate::device::{check_gpu, Device, DeviceChoice};
use crate::error::{Error, Result};
use crate::model_info::ModelInfo;
use crate::runtime::{environment, loaded_library, RuntimeOptions};

/// The three heads of one batch, C-ordered. `logits` and `sigma` stay in the tensors ONNX
/// Runtime wrote (its arena), shared by reference count: no copy of the 2 x B x N x H x W
/// floats per batch, and the arena's pages are reused from batch to batch.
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

/// An ONNX session of the exported PlaneDepth network.
pub struct Network {
    session: Session,
    /// Custom metadata (`metadata_props`) of the model file.
    pub metadata: HashMap<String, String>,
    /// The device the session runs on.
    pub device: DeviceChoice,
}

/// The device to use for `requested`, after the GPU checks ([`crate::device`]).
fn choose_device(requested: Device) -> Result<DeviceChoice> {
    let lib = loaded_library().ok_or_else(|| Error::RuntimeEnvironment {
        message: "internal: no ONNX Runtime library loaded".into(),
    })?;
    let fail = |reason: String| Error::Device {
        device: requested.to_string(),
        reason,
    };
    Ok(match requested {
        Device::Cpu => DeviceChoice {
            device: Device::Cpu,
            note: None,
        },
        Device::Cuda(_) | Device::TensorRt(_) => {
            check_gpu(requested, lib).map_err(fail)?;
            DeviceChoice {
                device: requested,
                note: None,
            }
        }
        Device::Auto => match check_gpu(Device::Cuda(0), lib) {
            Ok(()) => DeviceChoice {
                device: Device::Cuda(0),
                note: None,
            },
            Err(why) => DeviceChoice {
                device: Device::Cpu,
                note: Some(why),
            },
        },
    })
}

fn network_err<R>(what: &str) -> impl FnOnce(ort::Error<R>) -> Error + '_ {
    move |e| Error::Network {
        message: format!("{what}: {}", e.message()),
    }
}

impl Network {
    /// Opens `model` with the given session settings: all graph optimisations, the
    /// inter-op threads of `opts` (the graph is a chain: nothing to run in parallel),
    /// memory pattern and arena on.
    pub fn open(model: &Path, opts: &RuntimeOptions) -> Result<Self> {
        match Self::open_on(model, opts) {
            // `auto`: a CUDA provider that passed the checks but failed to register -> the CPU
            Err(Error::Device { reason, .. }) if opts.device == Device::Auto => {
                let cpu = RuntimeOptions {
                    device: Device::Cpu,
                    ..opts.clone()
                };
                let mut net = Self::open_on(model, &cpu)?;
                net.device.note = Some(reason);
                Ok(net)
            }
            r => r,
        }
    }

    fn open_on(model: &Path, opts: &RuntimeOptions) -> Result<Self> {
        planedepth_io::regular::open(model, planedepth_io::regular::MAX_MODEL_BYTES).map_err(
            |e| Error::ModelFile {
                path: model.to_path_buf(),
                problem: crate::error::with_sources(&e),
            },
        )?;
        let env = environment(opts.ort_lib.as_deref())?;
        fn session_err<R>(model: &Path) -> impl Fn(ort::Error<R>) -> Error + '_ {
            move |e| Error::Session {
                path: model.to_path_buf(),
                message: e.message().to_string(),
            }
        }
        let mut b = Session::builder(env).map_err(session_err(model))?;
        b = b
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(session_err(model))?;
        b = b
            .with_inter_threads(opts.inter_op_threads.max(1))
            .map_err(session_err(model))?;
        b = b.with_memory_pattern(true).map_err(session_err(model))?;
        b = b
            .with_intra_op_spinning(opts.spinning)
            .map_err(session_err(model))?;
        if opts.threads > 0 {
            b = b
                .with_intra_threads(opts.threads)
                .map_err(session_err(model))?;
        }
        let device = choose_device(opts.device)?;
        let gpu_err = |e: ort::Error<_>| Error::Device {
            device: device.device.to_string(),
            reason: format!("registering the provider failed: {}", e.message()),
        };
        match device.device {
            Device::Cuda(n) => {
                let cuda = ort::ep::CUDA::default().with_device_id(n as i32);
                b = b
                    .with_execution_providers([cuda.build().error_on_failure()])
                    .map_err(gpu_err)?;
            }
            Device::TensorRt(n) => {
                let trt = ort::ep::TensorRT::default().with_device_id(n as i32);
                let cuda = ort::ep::CUDA::default().with_device_id(n as i32);
                b = b
                    .with_execution_providers([
                        trt.build().error_on_failure(),
                        cuda.build().error_on_failure(),
                    ])
                    .map_err(gpu_err)?;
            }
            Device::Cpu | Device::Auto => {}
        }
        let session = b.commit_from_file(model).map_err(session_err(model))?;
        let mut metadata = HashMap::new();
        {
            let meta = session.metadata().map_err(session_err(model))?;
            for key in meta.custom_keys().map_err(session_err(model))? {
                if let Some(v) = meta.custom(&key) {
                    metadata.insert(key, v);
                }
            }
        }
        let net = Network {
            session,
            metadata,
            device,
        };
        net.check_io().map_err(|problem| Error::NotPlaneDepth {
            path: model.to_path_buf(),
            problem,
        })?;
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
    /// shapes ([`ModelInfo::check_graph`]); errors name the model `what`.
    pub fn info(&self, what: &str) -> Result<ModelInfo> {
        let info = ModelInfo::parse(&self.metadata, what)?;
        info.check_graph(
            &self.declared_shape("image"),
            &self.declared_shape("logits"),
            &self.declared_shape("residual"),
            what,
        )?;
        Ok(info)
    }

    fn check_io(&self) -> std::result::Result<(), String> {
        let ins: Vec<&str> = self.session.inputs().iter().map(|o| o.name()).collect();
        let outs: Vec<&str> = self.session.outputs().iter().map(|o| o.name()).collect();
        for want in ["image", "grid"] {
            if !ins.contains(&want) {
                return Err(format!("no input `{want}` (inputs: {ins:?})"));
            }
        }
        for want in ["logits", "sigma", "residual"] {
            if !outs.contains(&want) {
                return Err(format!("no output `{want}` (outputs: {outs:?})"));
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
            .map_err(network_err("image tensor"))?;
        let grid = Tensor::from_array(([batch, 2, height, width], grid))
            .map_err(network_err("grid tensor"))?;
        let mut outputs = self
            .session
            .run(ort::inputs!["image" => image, "grid" => grid])
            .map_err(network_err("running the network"))?;
        let mut take = |name: &str| -> Result<(Vec<usize>, DynValue)> {
            let v = outputs.remove(name).ok_or_else(|| Error::Network {
                message: format!("network gave no `{name}`"),
            })?;
            let what = format!("output `{name}`");
            let (shape, _) = v.try_extract_tensor::<f32>().map_err(network_err(&what))?;
            let shape = shape.iter().map(|&d| d.max(0) as usize).collect();
            Ok((shape, v))
        };
        let (ls, logits) = take("logits")?;
        let (ss, sigma) = take("sigma")?;
        let (rs, residual) = take("residual")?;
        let n = rs.get(1).copied().unwrap_or(0);
        if ls != [batch, n, height, width] || ss != ls || rs != [batch, n] {
            return Err(Error::Network {
                message: format!("network output shapes logits {ls:?}, sigma {ss:?}, residual {rs:?} do not agree with batch {batch} at {width}x{height}"),
            });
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
