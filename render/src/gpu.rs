//! The wgpu instance, adapter, device and queue every part of the renderer shares.

use std::future::Future;
use std::pin::pin;
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use crate::RenderError;

/// Which adapter to use.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuConfig {
    /// Prefer a CPU (software) adapter such as lavapipe: deterministic, and what CI
    /// has. Tests set it; interactive use leaves it off to get a real GPU.
    pub prefer_cpu: bool,
    /// Only an adapter whose name contains this (case-insensitive). `None` reads
    /// `WGPU_ADAPTER_NAME`.
    pub adapter_name: Option<String>,
    /// Backends to look at. `None` reads `WGPU_BACKEND`, else all compiled in.
    pub backends: Option<wgpu::Backends>,
    /// Longest wait for the GPU in a readback (software adapters are slow).
    pub poll_timeout: Duration,
}

impl Default for GpuConfig {
    fn default() -> Self {
        Self {
            prefer_cpu: false,
            adapter_name: None,
            backends: None,
            poll_timeout: Duration::from_secs(60),
        }
    }
}

impl GpuConfig {
    /// The configuration of tests: a CPU adapter if there is one.
    pub fn for_tests() -> Self {
        Self {
            prefer_cpu: true,
            poll_timeout: Duration::from_secs(300),
            ..Self::default()
        }
    }
}

/// Shared GPU handles (cheap to clone: wgpu handles are reference counted).
#[derive(Clone, Debug)]
pub struct Gpu {
    /// The instance (windows make their surfaces from it).
    pub instance: wgpu::Instance,
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter is.
    pub info: wgpu::AdapterInfo,
    /// Longest wait in a readback.
    pub poll_timeout: Duration,
}

/// Runs a future to completion on this thread. wgpu's native futures are ready at
/// once; this polls until they are.
pub fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = pin!(future);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = future.as_mut().poll(&mut cx) {
            return v;
        }
        std::thread::yield_now();
    }
}

fn rank(info: &wgpu::AdapterInfo, prefer_cpu: bool) -> u32 {
    use wgpu::DeviceType as T;
    match (info.device_type, prefer_cpu) {
        (T::Cpu, true) | (T::DiscreteGpu, false) => 0,
        (T::IntegratedGpu, _) | (T::DiscreteGpu, true) => 1,
        (T::VirtualGpu, _) => 2,
        (T::Cpu, false) => 3,
        (T::Other, _) => 4,
    }
}

impl Gpu {
    /// Picks an adapter and opens a device on it. Errors (never panics) when there is
    /// no adapter at all or none matches the requested name.
    pub fn new(config: &GpuConfig) -> Result<Self, RenderError> {
        let backends = config
            .backends
            .or_else(wgpu::Backends::from_env)
            .unwrap_or_else(wgpu::Backends::all);
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let name = config.adapter_name.clone().or_else(|| {
            std::env::var("WGPU_ADAPTER_NAME")
                .ok()
                .filter(|s| !s.is_empty())
        });
        let adapters = block_on(instance.enumerate_adapters(backends));
        let seen = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
            })
            .collect::<Vec<_>>()
            .join(", ");
        let wanted = match &name {
            Some(n) => format!("name containing {n:?}, backends {backends:?}"),
            None => format!("any, backends {backends:?}"),
        };
        let adapter = adapters
            .into_iter()
            .filter(|a| {
                name.as_ref()
                    .is_none_or(|n| a.get_info().name.to_lowercase().contains(&n.to_lowercase()))
            })
            .min_by_key(|a| rank(&a.get_info(), config.prefer_cpu))
            .ok_or(RenderError::NoAdapter { wanted, seen })?;
        let info = adapter.get_info();
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("vril-render"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::default(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device {
            adapter: info.name.clone(),
            msg: e.to_string(),
        })?;
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            info,
            poll_timeout: config.poll_timeout,
        })
    }

    /// `"name (backend, device type)"`.
    pub fn adapter_line(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(self.poll_timeout),
            })
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// Maps `buffer` for reading, waits, and hands its bytes to `read`.
    pub(crate) fn read_buffer<R>(
        &self,
        buffer: &wgpu::Buffer,
        read: impl FnOnce(&[u8]) -> R,
    ) -> Result<R, RenderError> {
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            // The receiver lives until after the wait below; a send error cannot happen
            // while it does, and would only mean nobody is waiting.
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv_timeout(self.poll_timeout)
            .map_err(|e| RenderError::Readback(format!("map callback: {e}")))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            read(&view)
        };
        buffer.unmap();
        Ok(out)
    }
}
