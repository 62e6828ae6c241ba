//! Without a usable adapter the renderer says so, and does not panic.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use vril_render::{Gpu, GpuConfig, RenderError};

#[test]
fn no_matching_adapter_is_a_clear_error() {
    let config = GpuConfig {
        adapter_name: Some("no-such-adapter-anywhere".into()),
        ..GpuConfig::for_tests()
    };
    let err = Gpu::new(&config).unwrap_err();
    assert!(matches!(err, RenderError::NoAdapter { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("no graphics adapter") && msg.contains("lavapipe"),
        "{msg}"
    );
}

#[test]
fn no_backend_at_all_is_a_clear_error() {
    let config = GpuConfig {
        backends: Some(wgpu::Backends::empty()),
        ..GpuConfig::for_tests()
    };
    let err = Gpu::new(&config).unwrap_err();
    assert!(matches!(err, RenderError::NoAdapter { .. }), "{err:?}");
}
