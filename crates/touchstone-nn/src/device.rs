//! Backend choice. burn 0.22 picks the backend at run time from the `Device` value; the
//! pure-Rust `flex` CPU backend is the default, GPU backends need their cargo feature.

use burn::tensor::Device;

/// The device named by `TOUCHSTONE_DEVICE` (`cpu`/`flex`, `wgpu`, `cuda`), else flex.
pub fn inference_device() -> Device {
    match std::env::var("TOUCHSTONE_DEVICE").as_deref() {
        #[cfg(feature = "wgpu")]
        Ok("wgpu") => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        #[cfg(feature = "cuda")]
        Ok("cuda") => Device::cuda(0),
        _ => Device::flex(),
    }
}

/// The same device with autodiff, for training.
pub fn training_device() -> Device {
    inference_device().autodiff()
}
