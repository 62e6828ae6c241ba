//! OpenXR: the loader, the runtime, the headset. This is the one module where unsafe
//! code is allowed (loading the loader library; the Vulkan interop of the headset
//! session joins it here), each block with its safety argument.
//!
//! [`probe`] finds out, without ever panicking, what a machine offers: no loader, a
//! loader without a runtime (the usual desktop), or a runtime with its name, the
//! headset and its recommended eye sizes. `vril teleop --xr` prints the probe and,
//! when there is no headset to draw into, says what is missing and how to install it,
//! and runs the desktop window instead.
#![allow(unsafe_code)]

use openxr as xr;

pub mod session;

pub use session::{ControllerState, EyeImage, FrameOutcome, XrHeadset, XrOptions};

/// The loader's file names, tried in order: the development link (Debian's
/// `libopenxr-dev`), then the versioned library (`libopenxr-loader1` alone).
pub const LOADER_NAMES: [&str; 2] = ["libopenxr_loader.so", "libopenxr_loader.so.1"];

/// How to get a runtime, for the message when there is none.
pub const RUNTIME_HELP: &str = "install an OpenXR runtime and make it active: Monado \
(https://monado.freedesktop.org, `monado-service`), SteamVR, or a vendor runtime; the \
loader finds it through XR_RUNTIME_JSON or /etc/xdg/openxr/1/active_runtime.json";

/// A headset's eye, as the runtime recommends it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct EyeSize {
    /// Recommended width (pixels).
    pub width: u32,
    /// Recommended height (pixels).
    pub height: u32,
}

/// What OpenXR offers on this machine.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum XrProbe {
    /// No loader library could be opened.
    NoLoader {
        /// What opening each name said.
        tried: Vec<String>,
    },
    /// The loader is there but no runtime answered.
    NoRuntime {
        /// The loader file that opened.
        loader: String,
        /// The runtime error.
        error: String,
    },
    /// A runtime without `XR_KHR_vulkan_enable2`, which vril's renderer needs.
    NoVulkan {
        /// The runtime's name.
        runtime: String,
    },
    /// A runtime, but no headset connected.
    NoHeadset {
        /// The runtime's name.
        runtime: String,
        /// The error of `xrGetSystem`.
        error: String,
    },
    /// A runtime and a headset.
    Ready {
        /// The runtime's name and version.
        runtime: String,
        /// The system's name.
        system: String,
        /// The stereo view configuration's eyes.
        eyes: Vec<EyeSize>,
    },
}

impl XrProbe {
    /// Why a headset session cannot run here, in words a person can act on; `None`
    /// when it can.
    pub fn missing(&self) -> Option<String> {
        match self {
            Self::NoLoader { tried } => Some(format!(
                "no OpenXR loader ({}); install Debian's libopenxr-loader1 (or your \
                 distribution's OpenXR loader), then {RUNTIME_HELP}",
                tried.join("; ")
            )),
            Self::NoRuntime { loader, error } => Some(format!(
                "the OpenXR loader ({loader}) found no runtime ({error}); {RUNTIME_HELP}"
            )),
            Self::NoVulkan { runtime } => Some(format!(
                "the OpenXR runtime {runtime} lacks XR_KHR_vulkan_enable2, which vril's \
                 Vulkan renderer needs"
            )),
            Self::NoHeadset { runtime, error } => Some(format!(
                "the OpenXR runtime {runtime} reports no headset ({error}); connect one \
                 and start the runtime's service"
            )),
            Self::Ready { .. } => None,
        }
    }
}

pub(crate) fn load_entry() -> Result<(xr::Entry, String), Vec<String>> {
    let mut tried = Vec::new();
    for name in LOADER_NAMES {
        // SAFETY: the library opened is the system's OpenXR loader, found by its
        // standard name in the dynamic linker's path; the crate's contract is that such
        // a library conforms to the OpenXR specification, which the Khronos loader does.
        match unsafe { xr::Entry::load_from(std::path::Path::new(name), &()) } {
            Ok(e) => return Ok((e, name.to_owned())),
            Err(e) => tried.push(format!("{name}: {e}")),
        }
    }
    Err(tried)
}

/// Finds out what OpenXR offers here: loader, runtime, Vulkan interop, headset.
pub fn probe() -> XrProbe {
    let (entry, loader) = match load_entry() {
        Ok(x) => x,
        Err(tried) => return XrProbe::NoLoader { tried },
    };
    let extensions = match entry.enumerate_extensions() {
        Ok(x) => x,
        Err(e) => {
            return XrProbe::NoRuntime {
                loader,
                error: e.to_string(),
            };
        }
    };
    let mut wanted = xr::ExtensionSet::default();
    wanted.khr_vulkan_enable2 = extensions.khr_vulkan_enable2;
    let info = xr::ApplicationInfo {
        application_name: "vril",
        application_version: 1,
        engine_name: "vril",
        engine_version: 1,
        // Debian's loader 1.0.20 rejects 1.1.
        api_version: xr::Version::new(1, 0, 0),
    };
    let instance = match entry.create_instance(&info, &wanted, &[], &()) {
        Ok(i) => i,
        Err(e) => {
            return XrProbe::NoRuntime {
                loader,
                error: e.to_string(),
            };
        }
    };
    let runtime = match instance.properties() {
        Ok(p) => format!("{} {}", p.runtime_name, p.runtime_version),
        Err(e) => format!("(unnamed: {e})"),
    };
    if !extensions.khr_vulkan_enable2 {
        return XrProbe::NoVulkan { runtime };
    }
    let system = match instance.system(xr::FormFactor::HEAD_MOUNTED_DISPLAY) {
        Ok(s) => s,
        Err(e) => {
            return XrProbe::NoHeadset {
                runtime,
                error: e.to_string(),
            };
        }
    };
    let name = instance
        .system_properties(system)
        .map(|p| p.system_name)
        .unwrap_or_else(|e| format!("(unnamed: {e})"));
    let eyes = instance
        .enumerate_view_configuration_views(system, xr::ViewConfigurationType::PRIMARY_STEREO)
        .map(|v| {
            v.iter()
                .map(|e| EyeSize {
                    width: e.recommended_image_rect_width,
                    height: e.recommended_image_rect_height,
                })
                .collect()
        })
        .unwrap_or_default();
    XrProbe::Ready {
        runtime,
        system: name,
        eyes,
    }
}
