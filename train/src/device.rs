//! Device selection at run time: flex on the CPU, wgpu only in builds with the `gpu` feature.

use burn::tensor::Device;

use crate::error::{Result, TrainError};

/// The `--device` choice of the CLI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceChoice {
    /// The flex CPU backend.
    Cpu,
    /// wgpu (needs the `gpu` feature).
    Wgpu,
    /// wgpu when compiled in, else the CPU.
    Auto,
}

impl std::str::FromStr for DeviceChoice {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "wgpu" | "gpu" => Ok(Self::Wgpu),
            "auto" => Ok(Self::Auto),
            other => Err(TrainError::Device(format!(
                "unknown device `{other}` (expected cpu, wgpu or auto)"
            ))),
        }
    }
}

/// Whether this build has the wgpu backend.
pub fn gpu_compiled() -> bool {
    cfg!(feature = "gpu")
}

/// The (non-autodiff) device for a choice; clear error for wgpu in a CPU-only build.
pub fn select(choice: DeviceChoice) -> Result<Device> {
    match choice {
        DeviceChoice::Cpu => Ok(Device::flex()),
        DeviceChoice::Wgpu => wgpu_device(),
        DeviceChoice::Auto => {
            if gpu_compiled() {
                wgpu_device()
            } else {
                Ok(Device::flex())
            }
        }
    }
}

#[cfg(feature = "gpu")]
fn wgpu_device() -> Result<Device> {
    Ok(Device::wgpu(Default::default()))
}

#[cfg(not(feature = "gpu"))]
fn wgpu_device() -> Result<Device> {
    Err(TrainError::Device(
        "this carp was built without the `gpu` feature; rebuild with `--features gpu` or use --device cpu".into(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_cpu_fallback() {
        assert_eq!("cpu".parse::<DeviceChoice>().unwrap(), DeviceChoice::Cpu);
        assert!(
            "tpu"
                .parse::<DeviceChoice>()
                .unwrap_err()
                .to_string()
                .contains("tpu")
        );
        assert!(select(DeviceChoice::Cpu).is_ok());
        if !gpu_compiled() {
            let e = select(DeviceChoice::Wgpu).unwrap_err().to_string();
            assert!(e.contains("gpu"), "{e}");
            assert!(select(DeviceChoice::Auto).is_ok());
        }
    }
}
