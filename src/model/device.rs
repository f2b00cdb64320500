//! Where a training runs: the `device` setting and how it becomes a libtorch device.
//!
//! libtorch's CUDA backend lives in `libtorch_cuda.so`, and nothing in our binaries refers to
//! a symbol of it, so the linker's `--as-needed` drops it and CUDA never registers: CUDA builds
//! of PyTorch then report no GPU. The worker opens it at run time instead, only when a GPU
//! driver is present, so that CPU machines do not pay for loading the CUDA libraries.

use std::ffi::CString;
use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// Where the work runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Device {
    Cpu,
    Cuda,
}

/// The `device` of the training settings. It enters a stage's key through the numerics class
/// it resolves to (`model::numerics`): exact numerics run on the CPU whatever it says.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DeviceSetting {
    Cpu,
    Cuda,
    /// CUDA when a GPU is visible, else the CPU.
    #[default]
    Auto,
}

/// A GPU driver is loaded: the first condition for CUDA, checked without loading CUDA.
pub(crate) fn driver_present() -> bool {
    Path::new("/proc/driver/nvidia/version").exists() || Path::new("/dev/nvidia0").exists()
}

/// Opens libtorch's CUDA backend once (from the library path or the binary's rpath); whether
/// it loaded.
fn load_cuda_backend() -> Result<(), String> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let name = CString::new("libtorch_cuda.so").expect("no NUL");
            // SAFETY: dlopen with a valid C string; RTLD_GLOBAL so that the backend's static
            // initialisers register CUDA with the already loaded libtorch_cpu.
            let handle = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
            if handle.is_null() {
                // SAFETY: dlerror returns a thread-local C string or null.
                let err = unsafe { libc::dlerror() };
                let msg = if err.is_null() {
                    "unknown error".to_string()
                } else {
                    // SAFETY: non-null, NUL-terminated, valid until the next dl call.
                    unsafe { std::ffi::CStr::from_ptr(err) }
                        .to_string_lossy()
                        .into_owned()
                };
                Err(msg)
            } else {
                Ok(())
            }
        })
        .clone()
}

/// The libtorch device a numerics class runs on.
pub fn resolve(device: Device) -> Result<tch::Device> {
    match device {
        Device::Cpu => Ok(tch::Device::Cpu),
        Device::Cuda => {
            if !driver_present() {
                bail!(
                    "a fast key made for a GPU (device: cuda, or auto where the key was made), \
                     but this machine has no NVIDIA driver (/proc/driver/nvidia/version)"
                );
            }
            if let Err(e) = load_cuda_backend() {
                bail!(
                    "device: cuda, but libtorch's CUDA backend did not load ({e}); the \
                     libtorch the worker runs with must be a CUDA build"
                );
            }
            if !tch::Cuda::is_available() {
                bail!("device: cuda, but libtorch sees no CUDA device");
            }
            Ok(tch::Device::Cuda(0))
        }
    }
}

/// The device's words for a model's provenance: `cpu`, `cuda:0 (1 device)`.
pub fn describe(device: tch::Device) -> String {
    match device {
        tch::Device::Cuda(i) => format!("cuda:{i} ({} devices)", tch::Cuda::device_count()),
        _ => "cpu".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_is_the_cpu_and_cuda_needs_a_driver() {
        assert_eq!(resolve(Device::Cpu).unwrap(), tch::Device::Cpu);
        if !driver_present() {
            let err = resolve(Device::Cuda).unwrap_err().to_string();
            assert!(err.contains("no NVIDIA driver"), "{err}");
        }
    }

    #[test]
    fn the_setting_reads_as_the_yaml_writes_it() {
        let d: DeviceSetting = serde_json::from_str("\"cuda\"").unwrap();
        assert_eq!(d, DeviceSetting::Cuda);
        assert_eq!(DeviceSetting::default(), DeviceSetting::Auto);
    }
}
