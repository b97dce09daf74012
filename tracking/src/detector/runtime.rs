//! Loading ONNX Runtime at run time and opening sessions on it.
//!
//! ort's `load-dynamic` loads `libonnxruntime` with `dlopen`; nothing is linked or downloaded at
//! build time. The library is the configured path, else `ORT_DYLIB_PATH`. We resolve and check the
//! path ourselves before touching ort, because ort, left to itself, panics when no library loads.
//! One process holds one library (ort keeps it in a global), so asking for a second, different path
//! is an error rather than a silent use of the first.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::environment::Environment;
use ort::session::Session;
use ort::value::ValueType;

use super::error::DetectorError;

/// The loaded library and the environment every session shares.
struct Runtime {
    library: PathBuf,
    environment: Environment,
}

static RUNTIME: OnceLock<Runtime> = OnceLock::new();
static LOADING: Mutex<()> = Mutex::new(());

/// The library to load: `configured`, else `ORT_DYLIB_PATH`.
pub fn resolve_library(configured: Option<&Path>) -> Result<PathBuf, DetectorError> {
    let path = match configured {
        Some(p) => p.to_path_buf(),
        None => match std::env::var_os("ORT_DYLIB_PATH") {
            Some(p) if !p.is_empty() => PathBuf::from(p),
            _ => return Err(DetectorError::NoRuntime),
        },
    };
    if !path.is_file() {
        return Err(DetectorError::RuntimeNotFound { path });
    }
    Ok(path)
}

/// Loads the runtime library once per process and gives the shared environment.
fn environment(configured: Option<&Path>) -> Result<&'static Environment, DetectorError> {
    let requested = resolve_library(configured)?;
    let _one_loader = LOADING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(rt) = RUNTIME.get() {
        let same = rt.library == requested || rt.library.canonicalize().ok() == requested.canonicalize().ok();
        if !same {
            return Err(DetectorError::RuntimeConflict { loaded: rt.library.clone(), requested });
        }
        return Ok(&rt.environment);
    }
    let load_error = |message: String| DetectorError::RuntimeLoad { path: requested.clone(), message };
    let builder = ort::init_from(&requested).map_err(|e| load_error(e.to_string()))?;
    let environment = builder.with_name("sitetwin").with_telemetry(false).build().map_err(|e| load_error(e.to_string()))?;
    Ok(&RUNTIME.get_or_init(|| Runtime { library: requested, environment }).environment)
}

/// A session on `model` with `intra_threads` intra-op threads (and no inter-op parallelism: our
/// graphs are sequential and the server parallelises over cameras).
pub fn open_session(model: &Path, runtime: Option<&Path>, intra_threads: usize) -> Result<Session, DetectorError> {
    if !model.is_file() {
        return Err(DetectorError::Model { path: model.to_path_buf(), message: "file not found".into() });
    }
    let env = environment(runtime)?;
    let model_error = |e: ort::Error| DetectorError::Model { path: model.to_path_buf(), message: e.to_string() };
    let builder_error = |e: ort::Error<ort::session::builder::SessionBuilder>| model_error(e.into());
    let builder = Session::builder(env).map_err(model_error)?;
    let builder = builder.with_intra_threads(intra_threads).map_err(builder_error)?;
    let builder = builder.with_inter_threads(1).map_err(builder_error)?;
    // Spinning threads would burn the cores the other cameras' detectors need.
    let mut builder = builder.with_intra_op_spinning(false).map_err(builder_error)?;
    builder.commit_from_file(model).map_err(model_error)
}

/// The single float input of a model: its name and `[N, 3, H, W]` shape (−1 where dynamic).
pub fn image_input(session: &Session, model: &Path) -> Result<(String, Vec<i64>), DetectorError> {
    let bad = |message: String| DetectorError::Model { path: model.to_path_buf(), message };
    let [input] = session.inputs() else {
        return Err(bad(format!("has {} inputs; a YOLO / ReID export has one image input", session.inputs().len())));
    };
    let shape = float_tensor_shape(input.dtype())
        .ok_or_else(|| bad(format!("input `{}` is not a float32 tensor (export without `half=True`)", input.name())))?;
    if shape.len() != 4 || shape[1] != 3 {
        return Err(bad(format!("input `{}` has shape {shape:?}; expected [N, 3, H, W] RGB", input.name())));
    }
    Ok((input.name().to_string(), shape))
}

/// The first output of a model: its name and shape (−1 where dynamic).
pub fn first_output(session: &Session, model: &Path) -> Result<(String, Vec<i64>), DetectorError> {
    let bad = |message: String| DetectorError::Model { path: model.to_path_buf(), message };
    let output = session.outputs().first().ok_or_else(|| bad("has no outputs".into()))?;
    let shape = float_tensor_shape(output.dtype()).ok_or_else(|| bad(format!("output `{}` is not a float32 tensor", output.name())))?;
    Ok((output.name().to_string(), shape))
}

fn float_tensor_shape(dtype: &ValueType) -> Option<Vec<i64>> {
    match dtype {
        ValueType::Tensor { ty: ort::value::TensorElementType::Float32, shape, .. } => Some(shape.to_vec()),
        _ => None,
    }
}

/// Whether the batch axis of a shape is dynamic, else its fixed size.
pub fn batch_of(shape: &[i64]) -> Option<usize> {
    (shape[0] > 0).then_some(shape[0] as usize)
}

/// Runs `session` on one `[n, 3, h, w]` float tensor and hands the first output's shape and values
/// to `read` (without copying them out of ONNX Runtime's buffer).
pub fn run<T>(
    session: &mut Session,
    input: &str,
    shape: [usize; 4],
    data: &[f32],
    read: impl FnOnce(&[i64], &[f32]) -> Result<T, DetectorError>,
) -> Result<T, DetectorError> {
    let inference = |e: ort::Error| DetectorError::Inference(e.to_string());
    let tensor = ort::value::TensorRef::from_array_view((shape, data)).map_err(inference)?;
    let outputs = session.run(ort::inputs![input => tensor]).map_err(inference)?;
    let (out_shape, values) = outputs[0].try_extract_tensor::<f32>().map_err(inference)?;
    read(out_shape, values)
}
