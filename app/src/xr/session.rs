//! The headset session: an OpenXR instance with `XR_KHR_vulkan_enable2`, the Vulkan
//! instance and device created through the runtime and handed to wgpu 30 through
//! wgpu-hal, one swapchain per eye whose images are wgpu textures, the reference space,
//! and the actions of the right controller. Everything unsafe about the headset is in
//! this file; [`XrHeadset`] is safe to use.
//!
//! Teardown order (the runtime may touch the Vulkan objects until its session is gone):
//! the wgpu textures of the swapchain images, then the swapchains, spaces and session,
//! then the wgpu device and instance (which own the Vulkan device and instance), then
//! the OpenXR instance. [`XrHeadset`]'s fields are declared in that order, and whoever
//! holds a clone of [`XrHeadset::gpu`] must drop it before the headset.

use std::ffi::{CStr, c_void};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{Context, bail};
use ash::vk::{self, Handle};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use openxr as xr;
use vril_render::{Frustum, Gpu, wgpu};
use wgpu::hal;

use super::load_entry;

/// The Khronos validation layer, enabled by [`XrOptions::validation`].
pub const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// How the session is opened.
#[derive(Clone, Debug, Default)]
pub struct XrOptions {
    /// Enable the Vulkan validation layer on the instance the runtime creates, and count
    /// every error it reports ([`XrHeadset::validation_errors`]).
    pub validation: bool,
}

/// The interaction profiles vril suggests bindings for.
pub const PROFILES: [&str; 4] = [
    "/interaction_profiles/khr/simple_controller",
    "/interaction_profiles/htc/vive_controller",
    "/interaction_profiles/oculus/touch_controller",
    "/interaction_profiles/valve/index_controller",
];

/// What the right controller (and the left one's clutch and reset) said this frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControllerState {
    /// The right grip pose in the reference space, when the runtime tracks it.
    pub grip: Option<Isometry3<f64>>,
    /// The trigger's value (0 to 1; a click reads 0 or 1).
    pub trigger: f32,
    /// The clutch is held.
    pub clutch: bool,
    /// The record button went down this frame.
    pub record_pressed: bool,
    /// The reset button went down this frame.
    pub reset_pressed: bool,
}

/// One eye of a frame: where to draw and from where.
pub struct EyeImage<'a> {
    /// The swapchain image acquired for this frame, as a wgpu texture.
    pub texture: &'a wgpu::Texture,
    /// Its view.
    pub view: &'a wgpu::TextureView,
    /// Its format.
    pub format: wgpu::TextureFormat,
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// The eye's pose in the reference space (OpenXR view frame: x right, y up, z back).
    pub space_from_eye: Isometry3<f64>,
    /// Its field of view.
    pub frustum: Frustum,
}

/// One frame's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameOutcome {
    /// The runtime asked for pixels and got them (false: the frame was ended empty).
    pub rendered: bool,
    /// The eyes' poses in the reference space.
    pub eyes: Vec<Isometry3<f64>>,
}

struct Swapchain {
    // Field order is drop order: the textures before the swapchain they wrap.
    textures: Vec<(wgpu::Texture, wgpu::TextureView)>,
    handle: xr::Swapchain<xr::Vulkan>,
    width: u32,
    height: u32,
}

struct Actions {
    set: xr::ActionSet,
    grip: xr::Action<xr::Posef>,
    trigger: xr::Action<f32>,
    clutch: xr::Action<bool>,
    record: xr::Action<bool>,
    reset: xr::Action<bool>,
    right: xr::Path,
    left: xr::Path,
}

static VALIDATION_ERRORS: AtomicU64 = AtomicU64::new(0);
static VALIDATION_MESSAGES: Mutex<Vec<String>> = Mutex::new(Vec::new());

unsafe extern "system" fn on_validation_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user: *mut c_void,
) -> vk::Bool32 {
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        VALIDATION_ERRORS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the layer passes a valid callback-data structure whose message, when
        // not null, is a NUL-terminated string, both alive for this call.
        let text = unsafe {
            data.as_ref()
                .and_then(|d| d.message_as_c_str())
                .map(|m| m.to_string_lossy().into_owned())
        };
        if let (Some(t), Ok(mut v)) = (text, VALIDATION_MESSAGES.lock())
            && v.len() < 8
        {
            v.push(t);
        }
    }
    vk::FALSE
}

/// An OpenXR session drawing through wgpu.
pub struct XrHeadset {
    // Field order is teardown order (see the module's documentation).
    swapchains: Vec<Swapchain>,
    actions: Actions,
    right_grip_space: xr::Space,
    space: xr::Space,
    frame_stream: xr::FrameStream<xr::Vulkan>,
    frame_waiter: xr::FrameWaiter,
    session: xr::Session<xr::Vulkan>,
    gpu: Gpu,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    instance: xr::Instance,
    _entry: xr::Entry,
    /// The runtime's name and version.
    pub runtime: String,
    /// The system's name.
    pub system_name: String,
    /// The view configuration.
    pub view_configuration: String,
    /// Each eye's recommended size.
    pub recommended: Vec<[u32; 2]>,
    /// The reference space the poses are in (`stage` or `local`).
    pub space_kind: String,
    /// Every session state reached, in order.
    pub states: Vec<String>,
    state: xr::SessionState,
    running: bool,
    exit_requested: bool,
    /// Frames ended with a projection layer.
    pub frames_submitted: u64,
    /// The interaction profile bound to each hand (`[left, right]`).
    pub profiles: [Option<String>; 2],
    record_was: bool,
    reset_was: bool,
}

fn pose_to_isometry(p: &xr::Posef) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        f64::from(p.orientation.w),
        f64::from(p.orientation.x),
        f64::from(p.orientation.y),
        f64::from(p.orientation.z),
    ));
    let t = Translation3::new(
        f64::from(p.position.x),
        f64::from(p.position.y),
        f64::from(p.position.z),
    );
    Isometry3::from_parts(t, q)
}

fn finite_pose(p: &xr::Posef) -> bool {
    [
        p.orientation.x,
        p.orientation.y,
        p.orientation.z,
        p.orientation.w,
        p.position.x,
        p.position.y,
        p.position.z,
    ]
    .iter()
    .all(|v| v.is_finite())
        && (p.orientation.x.powi(2)
            + p.orientation.y.powi(2)
            + p.orientation.z.powi(2)
            + p.orientation.w.powi(2))
            > 0.5
}

impl XrHeadset {
    /// Opens the runtime's headset and a session drawing into it. Errors name what is
    /// missing (no loader, no runtime, no headset, no Vulkan interop).
    pub fn open(options: &XrOptions) -> anyhow::Result<Self> {
        let (entry, _loader) = load_entry().map_err(|tried| {
            anyhow::anyhow!(
                "no OpenXR loader ({}); {}",
                tried.join("; "),
                super::RUNTIME_HELP
            )
        })?;
        let available = entry
            .enumerate_extensions()
            .context("asking the OpenXR runtime for its extensions")?;
        if !available.khr_vulkan_enable2 {
            bail!("the OpenXR runtime lacks XR_KHR_vulkan_enable2, which vril's renderer needs");
        }
        let mut wanted = xr::ExtensionSet::default();
        wanted.khr_vulkan_enable2 = true;
        let instance = entry
            .create_instance(
                &xr::ApplicationInfo {
                    application_name: "vril",
                    application_version: 1,
                    engine_name: "vril",
                    engine_version: 1,
                    // Debian's loader 1.0.20 rejects 1.1.
                    api_version: xr::Version::new(1, 0, 0),
                },
                &wanted,
                &[],
                &(),
            )
            .context("creating the OpenXR instance")?;
        let properties = instance.properties().context("the runtime's properties")?;
        let runtime = format!("{} {}", properties.runtime_name, properties.runtime_version);
        let system = instance
            .system(xr::FormFactor::HEAD_MOUNTED_DISPLAY)
            .with_context(|| format!("the OpenXR runtime {runtime} reports no headset"))?;
        let system_name = instance
            .system_properties(system)
            .map(|p| p.system_name)
            .unwrap_or_default();
        let view_type = xr::ViewConfigurationType::PRIMARY_STEREO;
        let views = instance
            .enumerate_view_configuration_views(system, view_type)
            .context("the headset's stereo view configuration")?;
        if views.len() != 2 {
            bail!(
                "the headset has {} views in its stereo configuration",
                views.len()
            );
        }
        let recommended: Vec<[u32; 2]> = views
            .iter()
            .map(|v| {
                [
                    v.recommended_image_rect_width,
                    v.recommended_image_rect_height,
                ]
            })
            .collect();
        let requirements = instance
            .graphics_requirements::<xr::Vulkan>(system)
            .context("the runtime's Vulkan requirements")?;
        let (gpu, messenger, raw) =
            vulkan_through_runtime(&instance, system, requirements, options.validation)?;

        // SAFETY: the handles are the Vulkan instance, physical device and device the
        // runtime created for this system above, with the graphics queue family
        // `raw.family` whose queue 0 wgpu submits to; they outlive the session, which is
        // dropped first (field order).
        let (session, frame_waiter, frame_stream) = unsafe {
            instance.create_session::<xr::Vulkan>(
                system,
                &xr::vulkan::SessionCreateInfo {
                    instance: raw.instance as _,
                    physical_device: raw.physical_device as _,
                    device: raw.device as _,
                    queue_family_index: raw.family,
                    queue_index: 0,
                },
            )
        }
        .context("creating the OpenXR session")?;

        let actions = Actions::new(&instance)?;
        session
            .attach_action_sets(&[&actions.set])
            .context("attaching vril's actions to the session")?;
        let spaces = session
            .enumerate_reference_spaces()
            .context("the session's reference spaces")?;
        let (kind, space_kind) = if spaces.contains(&xr::ReferenceSpaceType::STAGE) {
            (xr::ReferenceSpaceType::STAGE, "stage")
        } else {
            (xr::ReferenceSpaceType::LOCAL, "local")
        };
        let space = session
            .create_reference_space(kind, xr::Posef::IDENTITY)
            .context("the reference space")?;
        let right_grip_space = actions
            .grip
            .create_space(&session, actions.right, xr::Posef::IDENTITY)
            .context("the right grip's space")?;

        let formats = session
            .enumerate_swapchain_formats()
            .context("the runtime's swapchain formats")?;
        let (vk_format, format) = [
            (
                vk::Format::R8G8B8A8_SRGB,
                wgpu::TextureFormat::Rgba8UnormSrgb,
            ),
            (
                vk::Format::B8G8R8A8_SRGB,
                wgpu::TextureFormat::Bgra8UnormSrgb,
            ),
        ]
        .into_iter()
        .find(|(vk, _)| formats.contains(&(vk.as_raw() as u32)))
        .context("the runtime offers no 8-bit sRGB swapchain format")?;
        let mut swapchains = Vec::new();
        for (eye, size) in recommended.iter().enumerate() {
            swapchains.push(Swapchain::new(
                &session, &gpu, eye, *size, vk_format, format,
            )?);
        }
        Ok(Self {
            swapchains,
            actions,
            right_grip_space,
            space,
            frame_stream,
            frame_waiter,
            session,
            gpu,
            messenger,
            instance,
            _entry: entry,
            runtime,
            system_name,
            view_configuration: "primary_stereo".to_owned(),
            recommended,
            space_kind: space_kind.to_owned(),
            states: Vec::new(),
            state: xr::SessionState::UNKNOWN,
            running: false,
            exit_requested: false,
            frames_submitted: 0,
            profiles: [None, None],
            record_was: false,
            reset_was: false,
        })
    }

    /// The GPU the headset's images are drawn on (the runtime's Vulkan device).
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// The session's state now.
    pub fn state(&self) -> String {
        format!("{:?}", self.state).to_lowercase()
    }

    /// Whether the session reached FOCUSED (the runtime shows vril and routes input).
    pub fn focused(&self) -> bool {
        self.state == xr::SessionState::FOCUSED
    }

    /// Validation-layer errors counted since the process started, and the first few.
    pub fn validation_errors() -> (u64, Vec<String>) {
        let messages = VALIDATION_MESSAGES
            .lock()
            .map(|v| v.clone())
            .unwrap_or_default();
        (VALIDATION_ERRORS.load(Ordering::Relaxed), messages)
    }

    /// Handles the runtime's events: begins the session when READY, ends it when
    /// STOPPING. `Ok(false)` when the session is over (exiting, lost).
    pub fn poll_events(&mut self) -> anyhow::Result<bool> {
        let mut buffer = xr::EventDataBuffer::new();
        while let Some(event) = self
            .instance
            .poll_event(&mut buffer)
            .context("polling the runtime's events")?
        {
            match event {
                xr::Event::SessionStateChanged(e) => {
                    self.state = e.state();
                    self.states.push(format!("{:?}", e.state()).to_lowercase());
                    match e.state() {
                        xr::SessionState::READY => {
                            self.session
                                .begin(xr::ViewConfigurationType::PRIMARY_STEREO)
                                .context("beginning the session")?;
                            self.running = true;
                        }
                        xr::SessionState::STOPPING => {
                            self.session.end().context("ending the session")?;
                            self.running = false;
                        }
                        xr::SessionState::EXITING | xr::SessionState::LOSS_PENDING => {
                            self.running = false;
                            return Ok(false);
                        }
                        _ => {}
                    }
                }
                xr::Event::InstanceLossPending(_) => return Ok(false),
                xr::Event::InteractionProfileChanged(_) => self.read_profiles(),
                _ => {}
            }
        }
        Ok(true)
    }

    fn read_profiles(&mut self) {
        for (i, hand) in [self.actions.left, self.actions.right]
            .into_iter()
            .enumerate()
        {
            self.profiles[i] = self
                .session
                .current_interaction_profile(hand)
                .ok()
                .filter(|p| *p != xr::Path::NULL)
                .and_then(|p| self.instance.path_to_string(p).ok());
        }
    }

    /// Whether frames are running (between READY and STOPPING).
    pub fn running(&self) -> bool {
        self.running
    }

    /// Asks the runtime to end the session (it goes STOPPING, then EXITING).
    pub fn request_exit(&mut self) -> anyhow::Result<()> {
        if self.running && !self.exit_requested {
            self.session
                .request_exit()
                .context("asking the runtime to end the session")?;
            self.exit_requested = true;
        }
        Ok(())
    }

    /// Runs one frame: waits for the runtime's frame timing, reads the controllers,
    /// acquires both eyes' images, lets `draw` draw them (one submission), releases them
    /// and ends the frame with a projection layer. `draw` gets the controllers' state and
    /// the eyes; the runtime's wait is the only wait here (the physics runs elsewhere).
    pub fn frame(
        &mut self,
        draw: impl FnOnce(&Gpu, &ControllerState, &[EyeImage<'_>]) -> anyhow::Result<()>,
    ) -> anyhow::Result<FrameOutcome> {
        let timing = self.frame_waiter.wait().context("waiting for the frame")?;
        self.frame_stream.begin().context("beginning the frame")?;
        let blend = xr::EnvironmentBlendMode::OPAQUE;
        if !timing.should_render {
            self.frame_stream
                .end(timing.predicted_display_time, blend, &[])
                .context("ending an empty frame")?;
            return Ok(FrameOutcome {
                rendered: false,
                eyes: Vec::new(),
            });
        }
        let controllers = self.controllers(timing.predicted_display_time)?;
        let (_, views) = self
            .session
            .locate_views(
                xr::ViewConfigurationType::PRIMARY_STEREO,
                timing.predicted_display_time,
                &self.space,
            )
            .context("locating the eyes")?;
        if views.len() != self.swapchains.len() || !views.iter().all(|v| finite_pose(&v.pose)) {
            self.frame_stream
                .end(timing.predicted_display_time, blend, &[])
                .context("ending a frame without eye poses")?;
            return Ok(FrameOutcome {
                rendered: false,
                eyes: Vec::new(),
            });
        }
        let mut indices = Vec::new();
        for s in &mut self.swapchains {
            let i = s
                .handle
                .acquire_image()
                .context("acquiring an eye's image")?;
            s.handle
                .wait_image(xr::Duration::INFINITE)
                .context("waiting for an eye's image")?;
            indices.push(i as usize);
        }
        let eyes: Vec<EyeImage<'_>> = self
            .swapchains
            .iter()
            .zip(&indices)
            .zip(&views)
            .map(|((s, &i), v)| EyeImage {
                texture: &s.textures[i].0,
                view: &s.textures[i].1,
                format: s.textures[i].0.format(),
                width: s.width,
                height: s.height,
                space_from_eye: pose_to_isometry(&v.pose),
                frustum: Frustum::from_openxr_angles(
                    f64::from(v.fov.angle_left),
                    f64::from(v.fov.angle_right),
                    f64::from(v.fov.angle_up),
                    f64::from(v.fov.angle_down),
                ),
            })
            .collect();
        let drawn = draw(&self.gpu, &controllers, &eyes);
        let poses = eyes.iter().map(|e| e.space_from_eye).collect();
        drop(eyes);
        // Release whatever happened in `draw`: an acquired image must be released.
        for s in &mut self.swapchains {
            s.handle
                .release_image()
                .context("releasing an eye's image")?;
        }
        if let Err(e) = drawn {
            self.frame_stream
                .end(timing.predicted_display_time, blend, &[])
                .context("ending a frame that failed to draw")?;
            return Err(e);
        }
        let rect = |s: &Swapchain| xr::Rect2Di {
            offset: xr::Offset2Di { x: 0, y: 0 },
            extent: xr::Extent2Di {
                width: s.width as i32,
                height: s.height as i32,
            },
        };
        let projection_views: Vec<xr::CompositionLayerProjectionView<'_, xr::Vulkan>> = self
            .swapchains
            .iter()
            .zip(&views)
            .map(|(s, v)| {
                xr::CompositionLayerProjectionView::new()
                    .pose(v.pose)
                    .fov(v.fov)
                    .sub_image(
                        xr::SwapchainSubImage::new()
                            .swapchain(&s.handle)
                            .image_array_index(0)
                            .image_rect(rect(s)),
                    )
            })
            .collect();
        let layer = xr::CompositionLayerProjection::new()
            .space(&self.space)
            .views(&projection_views);
        self.frame_stream
            .end(timing.predicted_display_time, blend, &[&layer])
            .context("ending the frame")?;
        self.frames_submitted += 1;
        Ok(FrameOutcome {
            rendered: true,
            eyes: poses,
        })
    }

    fn controllers(&mut self, time: xr::Time) -> anyhow::Result<ControllerState> {
        let a = &self.actions;
        self.session
            .sync_actions(&[(&a.set).into()])
            .context("reading the controllers")?;
        let located = self
            .right_grip_space
            .locate(&self.space, time)
            .context("locating the right grip")?;
        let tracked = located.location_flags.contains(
            xr::SpaceLocationFlags::POSITION_VALID | xr::SpaceLocationFlags::ORIENTATION_VALID,
        );
        let grip = (tracked && finite_pose(&located.pose)).then(|| pose_to_isometry(&located.pose));
        let trigger = a
            .trigger
            .state(&self.session, a.right)
            .map(|s| {
                if s.current_state.is_finite() {
                    s.current_state.clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .unwrap_or(0.0);
        let held = |action: &xr::Action<bool>, hand: xr::Path| {
            action
                .state(&self.session, hand)
                .map(|s| s.current_state)
                .unwrap_or(false)
        };
        let clutch = held(&a.clutch, a.right) || held(&a.clutch, a.left);
        let record = held(&a.record, a.right);
        let reset = held(&a.reset, a.left);
        let state = ControllerState {
            grip,
            trigger,
            clutch,
            record_pressed: record && !self.record_was,
            reset_pressed: reset && !self.reset_was,
        };
        self.record_was = record;
        self.reset_was = reset;
        if self.profiles.iter().all(Option::is_none) {
            self.read_profiles();
        }
        Ok(state)
    }

    /// Reads an eye's last drawn image back (sRGB RGBA8, top-left first). Call it from
    /// inside [`XrHeadset::frame`]'s `draw`, after drawing: it leaves the image in the
    /// colour-attachment state the runtime expects at release.
    pub fn read_eye(gpu: &Gpu, eye: &EyeImage<'_>) -> anyhow::Result<Vec<u8>> {
        let mut rgba =
            vril_render::read_colour_texture(gpu, eye.texture, wgpu::TextureUses::COLOR_TARGET)?;
        if eye.format == wgpu::TextureFormat::Bgra8UnormSrgb {
            for p in rgba.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        Ok(rgba)
    }
}

impl Drop for XrHeadset {
    fn drop(&mut self) {
        // Let the GPU finish with the images before the runtime takes them back.
        let _ = self.gpu.wait();
        self.swapchains.clear();
        if let Some((utils, messenger)) = self.messenger.take() {
            // SAFETY: the messenger was created on this instance by this module and
            // nothing else holds it; the instance is still alive (wgpu owns it, and
            // `self.gpu` has not been dropped yet).
            unsafe { utils.destroy_debug_utils_messenger(messenger, None) };
        }
        // The remaining fields drop in declaration order: actions, spaces, frame
        // stream and waiter, session, then the wgpu device and instance, then OpenXR.
    }
}

impl Actions {
    fn new(instance: &xr::Instance) -> anyhow::Result<Self> {
        let path = |p: &str| {
            instance
                .string_to_path(p)
                .with_context(|| format!("the OpenXR path {p}"))
        };
        let right = path("/user/hand/right")?;
        let left = path("/user/hand/left")?;
        let set = instance
            .create_action_set("teleop", "vril teleoperation", 0)
            .context("vril's action set")?;
        let hands = [left, right];
        let grip = set.create_action::<xr::Posef>("gripper_pose", "Gripper pose", &hands)?;
        let trigger = set.create_action::<f32>("gripper_close", "Close the gripper", &hands)?;
        let clutch = set.create_action::<bool>("clutch", "Clutch", &hands)?;
        let record = set.create_action::<bool>("record", "Record or stop", &hands)?;
        let reset = set.create_action::<bool>("reset", "New initial state", &hands)?;
        // (profile, [(action, binding path)]).
        let simple = "/interaction_profiles/khr/simple_controller";
        let b = |profile: &str, list: &[(&dyn BindTo, &str)]| -> anyhow::Result<()> {
            let mut bindings = Vec::new();
            for (action, p) in list {
                bindings.push(action.binding(path(p)?));
            }
            instance
                .suggest_interaction_profile_bindings(path(profile)?, &bindings)
                .with_context(|| format!("suggesting bindings for {profile}"))
        };
        // The simple controller has select and menu only: the right select closes the
        // gripper, the left select is the clutch, the right menu records, the left menu
        // resets.
        b(
            simple,
            &[
                (&grip, "/user/hand/right/input/grip/pose"),
                (&trigger, "/user/hand/right/input/select/click"),
                (&clutch, "/user/hand/left/input/select/click"),
                (&record, "/user/hand/right/input/menu/click"),
                (&reset, "/user/hand/left/input/menu/click"),
            ],
        )?;
        b(
            PROFILES[1],
            &[
                (&grip, "/user/hand/right/input/grip/pose"),
                (&trigger, "/user/hand/right/input/trigger/value"),
                (&clutch, "/user/hand/right/input/squeeze/click"),
                (&record, "/user/hand/right/input/menu/click"),
                (&reset, "/user/hand/left/input/menu/click"),
            ],
        )?;
        b(
            PROFILES[2],
            &[
                (&grip, "/user/hand/right/input/grip/pose"),
                (&trigger, "/user/hand/right/input/trigger/value"),
                (&clutch, "/user/hand/right/input/squeeze/value"),
                (&record, "/user/hand/right/input/a/click"),
                (&reset, "/user/hand/left/input/menu/click"),
            ],
        )?;
        b(
            PROFILES[3],
            &[
                (&grip, "/user/hand/right/input/grip/pose"),
                (&trigger, "/user/hand/right/input/trigger/value"),
                (&clutch, "/user/hand/right/input/squeeze/value"),
                (&record, "/user/hand/right/input/a/click"),
                (&reset, "/user/hand/left/input/b/click"),
            ],
        )?;
        Ok(Self {
            set,
            grip,
            trigger,
            clutch,
            record,
            reset,
            right,
            left,
        })
    }
}

/// An action a binding can name (the suggested bindings mix action types).
trait BindTo {
    fn binding(&self, path: xr::Path) -> xr::Binding<'_>;
}

impl<T: xr::ActionTy> BindTo for xr::Action<T> {
    fn binding(&self, path: xr::Path) -> xr::Binding<'_> {
        xr::Binding::new(self, path)
    }
}

/// The raw Vulkan handles the session is created with.
struct RawVulkan {
    instance: u64,
    physical_device: u64,
    device: u64,
    family: u32,
}

type Messenger = Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>;

/// Creates the Vulkan instance and device through the runtime (`XR_KHR_vulkan_enable2`)
/// with the extensions and features wgpu-hal needs, and wraps them as a [`Gpu`].
fn vulkan_through_runtime(
    instance: &xr::Instance,
    system: xr::SystemId,
    requirements: xr::vulkan::Requirements,
    validation: bool,
) -> anyhow::Result<(Gpu, Messenger, RawVulkan)> {
    // SAFETY: loading the system's Vulkan loader library (libvulkan.so.1), which is
    // what wgpu itself does; the library conforms to the Vulkan specification.
    let vk_entry = unsafe { ash::Entry::load() }
        .context("loading the Vulkan loader (Debian: libvulkan1 and mesa-vulkan-drivers)")?;
    let max = requirements.max_api_version_supported;
    let min = requirements.min_api_version_supported;
    // The newest Vulkan wgpu-hal 30 knows (1.3), within the runtime's range.
    let minor = if max.major() > 1 {
        3
    } else {
        u32::from(max.minor()).min(3)
    };
    let api_version = vk::make_api_version(0, 1, minor.max(u32::from(min.minor())).max(1), 0);
    let flags = wgpu::InstanceFlags::empty();
    let mut extensions = hal::vulkan::Instance::desired_extensions(&vk_entry, api_version, flags)
        .context("the Vulkan instance extensions wgpu wants")?;
    let mut layers: Vec<*const std::ffi::c_char> = Vec::new();
    if validation {
        // SAFETY: a plain query of the loader's layer list.
        let have = unsafe { vk_entry.enumerate_instance_layer_properties() }
            .context("the Vulkan layers")?;
        if !have
            .iter()
            .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER))
        {
            bail!("the Vulkan validation layer is not installed (Debian: vulkan-validationlayers)");
        }
        layers.push(VALIDATION_LAYER.as_ptr());
        if !extensions.contains(&ash::ext::debug_utils::NAME) {
            extensions.push(ash::ext::debug_utils::NAME);
        }
    }
    let extension_ptrs: Vec<*const std::ffi::c_char> =
        extensions.iter().map(|e| e.as_ptr()).collect();
    let app = vk::ApplicationInfo::default()
        .application_name(c"vril")
        .application_version(1)
        .engine_name(c"vril")
        .engine_version(1)
        .api_version(api_version);
    let create = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_extension_names(&extension_ptrs)
        .enabled_layer_names(&layers);
    // SAFETY: the same function type: the loader's own vkGetInstanceProcAddr, which the
    // OpenXR binding declares with the same C signature under its own name.
    let get_instance_proc_addr = unsafe {
        std::mem::transmute::<vk::PFN_vkGetInstanceProcAddr, xr::sys::platform::VkGetInstanceProcAddr>(
            vk_entry.static_fn().get_instance_proc_addr,
        )
    };
    // SAFETY: `create` and everything it points at live across the call; the
    // function pointer is the loader's vkGetInstanceProcAddr (above).
    let raw_instance = unsafe {
        instance.create_vulkan_instance(
            system,
            get_instance_proc_addr,
            &create as *const _ as *const _,
        )
    }
    .context("the runtime creating the Vulkan instance")?
    .map_err(|e| {
        anyhow::anyhow!(
            "vkCreateInstance through the runtime: {:?}",
            vk::Result::from_raw(e)
        )
    })?;
    let vk_instance_handle = vk::Instance::from_raw(raw_instance as u64);
    // SAFETY: the handle is the instance just created from this entry.
    let vk_instance = unsafe { ash::Instance::load(vk_entry.static_fn(), vk_instance_handle) };
    let messenger = if validation {
        let utils = ash::ext::debug_utils::Instance::new(&vk_entry, &vk_instance);
        let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                    | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_validation_message));
        // SAFETY: the instance has VK_EXT_debug_utils enabled (added above); the
        // callback is a plain function that lives for the whole program.
        let m = unsafe { utils.create_debug_utils_messenger(&info, None) }
            .context("the validation layer's messenger")?;
        Some((utils, m))
    } else {
        None
    };
    // SAFETY: the raw instance was created from `vk_entry` with `api_version`, a
    // superset of `desired_extensions` and no wgpu instance flags; wgpu takes
    // ownership (no drop callback) and destroys it after its last user.
    let hal_instance = unsafe {
        hal::vulkan::Instance::from_raw(
            vk_entry.clone(),
            vk_instance.clone(),
            api_version,
            0,
            None,
            extensions,
            flags,
            wgpu::MemoryBudgetThresholds::default(),
            false,
            None,
        )
    }
    .context("wrapping the runtime's Vulkan instance for wgpu")?;
    // SAFETY: the instance handle is valid (created above).
    let raw_phd = unsafe { instance.vulkan_graphics_device(system, raw_instance) }
        .context("the runtime's choice of GPU")?;
    let phd = vk::PhysicalDevice::from_raw(raw_phd as u64);
    let exposed = hal_instance
        .expose_adapter(phd)
        .context("the runtime's GPU is not one wgpu can use")?;
    // SAFETY: a plain query on a physical device of this instance.
    let families = unsafe { vk_instance.get_physical_device_queue_family_properties(phd) };
    let family = families
        .iter()
        .position(|f| f.queue_flags.contains(vk::QueueFlags::GRAPHICS))
        .context("the runtime's GPU has no graphics queue")? as u32;
    let features = wgpu::Features::empty();
    let device_extensions = exposed.adapter.required_device_extensions(features);
    let mut physical_features = exposed
        .adapter
        .physical_device_features(&device_extensions, features);
    let device_extension_ptrs: Vec<*const std::ffi::c_char> =
        device_extensions.iter().map(|e| e.as_ptr()).collect();
    let priorities = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(family)
        .queue_priorities(&priorities)];
    let device_create = physical_features.add_to_device_create(
        vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_extension_names(&device_extension_ptrs),
    );
    // SAFETY: `device_create` and what it points at live across the call; the
    // physical device is the runtime's choice on this instance; the function pointer
    // is as above.
    let raw_device = unsafe {
        instance.create_vulkan_device(
            system,
            get_instance_proc_addr,
            raw_phd,
            &device_create as *const _ as *const _,
        )
    }
    .context("the runtime creating the Vulkan device")?
    .map_err(|e| {
        anyhow::anyhow!(
            "vkCreateDevice through the runtime: {:?}",
            vk::Result::from_raw(e)
        )
    })?;
    // SAFETY: the handle is the device just created on `phd` of `vk_instance`.
    let ash_device = unsafe {
        ash::Device::load(
            vk_instance.fp_v1_0(),
            vk::Device::from_raw(raw_device as u64),
        )
    };
    let limits = exposed.capabilities.limits.clone();
    // SAFETY: the device was created from this adapter with `family`, the extensions
    // `required_device_extensions` gave and `physical_device_features`; wgpu takes
    // ownership of it (no drop callback).
    let open = unsafe {
        exposed.adapter.device_from_raw(
            ash_device,
            None,
            &device_extensions,
            features,
            &limits,
            &wgpu::MemoryHints::default(),
            family,
            0,
        )
    }
    .context("wrapping the runtime's Vulkan device for wgpu")?;
    // SAFETY: the instance, adapter and device are the ones wrapped above, each from
    // its parent.
    let wgpu_instance = unsafe { wgpu::Instance::from_hal::<hal::api::Vulkan>(hal_instance) };
    let adapter = unsafe { wgpu_instance.create_adapter_from_hal(exposed) };
    let info = adapter.get_info();
    // SAFETY: as above; no features are asked beyond the hal device's.
    let (device, queue) = unsafe {
        adapter.create_device_from_hal(
            open,
            &wgpu::DeviceDescriptor {
                label: Some("vril-xr"),
                required_features: features,
                required_limits: wgpu::Limits::default(),
                ..Default::default()
            },
        )
    }
    .context("the wgpu device on the runtime's Vulkan device")?;
    let gpu = Gpu {
        instance: wgpu_instance,
        adapter,
        device,
        queue,
        info,
        poll_timeout: Duration::from_secs(60),
    };
    let raw = RawVulkan {
        instance: raw_instance as u64,
        physical_device: raw_phd as u64,
        device: raw_device as u64,
        family,
    };
    Ok((gpu, messenger, raw))
}

impl Swapchain {
    fn new(
        session: &xr::Session<xr::Vulkan>,
        gpu: &Gpu,
        eye: usize,
        [width, height]: [u32; 2],
        vk_format: vk::Format,
        format: wgpu::TextureFormat,
    ) -> anyhow::Result<Self> {
        let handle = session
            .create_swapchain(&xr::SwapchainCreateInfo {
                create_flags: xr::SwapchainCreateFlags::EMPTY,
                usage_flags: xr::SwapchainUsageFlags::COLOR_ATTACHMENT
                    | xr::SwapchainUsageFlags::TRANSFER_SRC,
                format: vk_format.as_raw() as u32,
                sample_count: 1,
                width,
                height,
                face_count: 1,
                array_size: 1,
                mip_count: 1,
            })
            .with_context(|| format!("eye {eye}'s {width}x{height} swapchain"))?;
        let images = handle
            .enumerate_images()
            .context("the swapchain's images")?;
        let label = format!("xr eye {eye}");
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let mut textures = Vec::new();
        for image in images {
            let hal_desc = hal::TextureDescriptor {
                label: Some(&label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUses::COLOR_TARGET | wgpu::TextureUses::COPY_SRC,
                memory_flags: hal::MemoryFlags::empty(),
                view_formats: vec![],
            };
            // SAFETY: the device is the one the session was created with; the image
            // is the runtime's, made with exactly this size, format and usage
            // (colour attachment and transfer source); its memory is the runtime's
            // (External) and the no-op drop callback leaves it to the runtime, which
            // destroys it with the swapchain, after these textures (field order).
            let texture = unsafe {
                let hal_device = gpu
                    .device
                    .as_hal::<hal::api::Vulkan>()
                    .context("the wgpu device is not a Vulkan one")?;
                let raw = hal_device.texture_from_raw(
                    vk::Image::from_raw(image),
                    &hal_desc,
                    Some(Box::new(|| {})),
                    hal::vulkan::TextureMemory::External,
                );
                // The runtime moves an image to colour-attachment layout when it is
                // waited on and expects that layout back at release.
                gpu.device.create_texture_from_hal::<hal::api::Vulkan>(
                    raw,
                    &wgpu::TextureDescriptor {
                        label: Some(&label),
                        size,
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format,
                        usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                            | wgpu::TextureUsages::COPY_SRC,
                        view_formats: &[],
                    },
                    wgpu::TextureUses::COLOR_TARGET,
                )
            };
            let view = texture.create_view(&Default::default());
            textures.push((texture, view));
        }
        Ok(Self {
            textures,
            handle,
            width,
            height,
        })
    }
}

/// The reference space's frame in vril's world (z up, x forward from the robot):
/// OpenXR's y up and -z forward become world z up and x forward.
pub fn world_from_openxr_axes() -> UnitQuaternion<f64> {
    // Columns: where OpenXR's x (right), y (up) and z (back) point in the world.
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
        nalgebra::Matrix3::from_columns(&[-Vector3::y(), Vector3::z(), -Vector3::x()]),
    ))
}
