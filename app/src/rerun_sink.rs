//! Rerun: the one `--rerun` flag every subcommand shares (`spawn`, `save:OUT.rrd`,
//! `connect:ADDR`, `web`), and episodes drawn into a recording: colour and depth under the head
//! camera's `Pinhole` (so the viewer shows the 3-D cloud), robot frames, the target and
//! the intent arrow, controls and labels as time series, one timeline per episode, and
//! a blueprint that lays them out.

use crate::rerun;
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Isometry3;
use vril_learn::episode::{EpisodeFile, Sample};

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq)]
pub enum RerunTarget {
    /// Start a native viewer (the `rerun` executable, from `pip install rerun-sdk`).
    Spawn,
    /// Write an `.rrd` file.
    Save(PathBuf),
    /// Stream to a running viewer: `rerun+http://HOST:PORT/proxy`.
    Connect(String),
    /// Serve Rerun's web viewer and the gRPC stream it reads on loopback, and print the
    /// URL to open (the viewer's Wasm is built into vril: no network needed).
    Web,
}

impl std::str::FromStr for RerunTarget {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "spawn" {
            Ok(Self::Spawn)
        } else if s == "web" {
            Ok(Self::Web)
        } else if let Some(path) = s.strip_prefix("save:") {
            if path.is_empty() {
                return Err("--rerun save: needs a file, e.g. save:out.rrd".into());
            }
            Ok(Self::Save(PathBuf::from(path)))
        } else if let Some(addr) = s.strip_prefix("connect:") {
            let url = if addr.starts_with("rerun") {
                addr.to_owned()
            } else {
                format!("rerun+http://{addr}/proxy")
            };
            Ok(Self::Connect(url))
        } else {
            Err(format!(
                "--rerun {s:?}: use spawn, save:OUT.rrd, connect:HOST:PORT or web"
            ))
        }
    }
}

/// Opens a recording named `app` at `target`, laid out for episodes.
pub fn open(target: &RerunTarget, app: &str) -> anyhow::Result<rerun::RecordingStream> {
    let rec = connect(target, app)?;
    layout(None).send(&rec, rerun::blueprint::BlueprintActivation::default())?;
    EPISODE_LAYOUT_PENDING.store(true, std::sync::atomic::Ordering::Release);
    Ok(rec)
}

/// Set by [`open`]: the first episode logged sends the layout that shows its camera
/// image (a 2-D view must be rooted at one camera).
static EPISODE_LAYOUT_PENDING: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Opens a recording named `app` at `target`, laid out for training: the training and
/// validation loss terms over steps.
pub fn open_training(target: &RerunTarget, app: &str) -> anyhow::Result<rerun::RecordingStream> {
    use rerun::blueprint::{Blueprint, TimeSeriesView, Vertical};
    let rec = connect(target, app)?;
    Blueprint::new(Vertical::new([
        TimeSeriesView::new("training loss (Eq. 7 and its terms)")
            .with_origin("/training/train")
            .into(),
        TimeSeriesView::new("validation loss")
            .with_origin("/training/validation")
            .into(),
    ]))
    .send(&rec, rerun::blueprint::BlueprintActivation::default())?;
    Ok(rec)
}

fn connect(target: &RerunTarget, app: &str) -> anyhow::Result<rerun::RecordingStream> {
    let builder =
        rerun::RecordingStreamBuilder::new(rerun::ApplicationId::new_or_unknown(app.to_owned()));
    let rec = match target {
        RerunTarget::Spawn => builder.spawn().context(
            "starting the Rerun viewer (install it with `pip install rerun-sdk==0.36.3`, or use --rerun save:OUT.rrd)",
        )?,
        RerunTarget::Save(path) => builder
            .save(path)
            .with_context(|| format!("creating {}", path.display()))?,
        RerunTarget::Connect(url) => builder
            .connect_grpc_opts(url.clone())
            .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
        RerunTarget::Web => serve_web(builder)?,
    };
    rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    Ok(rec)
}

/// The web viewer's servers, kept for the life of the process (dropping one stops it).
static WEB_SERVERS: std::sync::Mutex<Vec<Box<dyn std::any::Any + Send>>> =
    std::sync::Mutex::new(Vec::new());
/// The URL of the web viewer this process serves, once it does.
static WEB_URL: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// A free TCP port on loopback.
fn free_port() -> anyhow::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
    Ok(l.local_addr()?.port())
}

/// Percent-encodes everything but ASCII letters and digits (what the viewer's `url=`
/// query parameter wants).
fn percent_encode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// Serves the gRPC stream and the web viewer on loopback; prints the URL.
fn serve_web(builder: rerun::RecordingStreamBuilder) -> anyhow::Result<rerun::RecordingStream> {
    let grpc_port = free_port()?;
    let rec = builder
        .serve_grpc_opts(
            "127.0.0.1",
            grpc_port,
            rerun::ServerOptions {
                memory_limit: rerun::MemoryLimit::from_fraction_of_total(0.25),
                ..Default::default()
            },
        )
        .with_context(|| format!("serving Rerun's gRPC stream on 127.0.0.1:{grpc_port}"))?;
    let proxy = format!("rerun+http://127.0.0.1:{grpc_port}/proxy");
    let server = rerun::web_viewer::WebViewerConfig {
        bind_ip: "127.0.0.1".to_owned(),
        connect_to: vec![proxy.clone()],
        open_browser: false,
        ..Default::default()
    }
    .host_web_viewer()
    .context("serving Rerun's web viewer")?;
    let url = format!("{}?url={}", server.server_url(), percent_encode(&proxy));
    eprintln!("Rerun web viewer: {url}");
    let _ = WEB_URL.set(url);
    WEB_SERVERS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .push(Box::new(server));
    Ok(rec)
}

/// With `--rerun web`, keeps the process (and so the viewer) serving after the work is
/// done, until it is interrupted; otherwise returns at once.
pub fn linger(target: Option<&RerunTarget>) {
    if target == Some(&RerunTarget::Web)
        && let Some(url) = WEB_URL.get()
    {
        eprintln!("the web viewer keeps serving at {url}; press Ctrl-C to stop");
        loop {
            std::thread::park();
        }
    }
}

/// vril's layout: the robot, the target and the camera's 3-D cloud on the left; the head
/// camera's colour image and the controls over time on the right.
/// With `episode`, the image and controls views show that episode: a 2-D view must be
/// rooted at the camera whose image it draws.
fn layout(episode: Option<&str>) -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{
        Blueprint, Horizontal, Spatial2DView, Spatial3DView, TimeSeriesView, Vertical,
    };
    let root = match episode {
        Some(name) => format!("/episodes/{name}"),
        None => "/episodes".to_owned(),
    };
    let camera = vril_learn::episode::CAMERA_FRAME;
    Blueprint::new(
        Horizontal::new([
            Spatial3DView::new("robot, target and cloud")
                .with_origin("/episodes")
                .into(),
            Vertical::new([
                Spatial2DView::new("head camera")
                    .with_origin(format!("{root}/{camera}"))
                    .with_contents([format!("{root}/{camera}/rgb")])
                    .into(),
                TimeSeriesView::new("control u_t")
                    .with_origin(format!("{root}/control"))
                    .into(),
            ])
            .into(),
        ])
        .with_column_shares([0.6, 0.4]),
    )
}

fn transform(p: &Isometry3<f64>) -> rerun::Transform3D {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    rerun::Transform3D::from_translation_rotation(
        [t.x as f32, t.y as f32, t.z as f32],
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    )
}

/// Logs one sample of episode `name` at its tick on the episode's own timeline.
pub fn log_sample(rec: &rerun::RecordingStream, name: &str, s: &Sample) -> anyhow::Result<()> {
    if EPISODE_LAYOUT_PENDING.swap(false, std::sync::atomic::Ordering::AcqRel) {
        layout(Some(name)).send(rec, rerun::blueprint::BlueprintActivation::default())?;
    }
    let o = &s.observation;
    let timeline = rerun::TimelineName::try_new(name)
        .map_err(|e| anyhow::anyhow!("timeline {name:?}: {e}"))?;
    rec.set_time_sequence(timeline, i64::from(o.tick()));
    let root = format!("episodes/{name}");
    let f = o.frame();
    let (w, h) = (f.width(), f.height());
    for (_, child, pose) in &s.frames {
        rec.log(format!("{root}/{child}"), &transform(pose))?;
    }
    let camera = format!("{root}/{}", vril_learn::episode::CAMERA_FRAME);
    let [fx, fy, cx, cy] = s.intrinsics;
    rec.log(
        camera.clone(),
        &rerun::Pinhole::from_focal_length_and_resolution(
            [fx as f32, fy as f32],
            [w as f32, h as f32],
        )
        .with_principal_point([cx as f32, cy as f32]),
    )?;
    rec.log(
        format!("{camera}/rgb"),
        &rerun::Image::from_rgb24(f.rgb().to_vec(), [w, h]),
    )?;
    let depth: Vec<u8> = f.depth_m().iter().flat_map(|d| d.to_le_bytes()).collect();
    rec.log(
        format!("{camera}/depth"),
        &rerun::DepthImage::from_data_type_and_bytes(depth, [w, h], rerun::ChannelDatatype::F32)
            .with_meter(1.0),
    )?;
    rec.log(format!("{root}/target"), &transform(&s.base_from_target))?;
    let tool = &s.gripper_points;
    let target = s.base_from_target.translation.vector;
    rec.log(
        format!("{root}/intent"),
        &rerun::Arrows3D::from_vectors([[
            (target.x - tool[0]) as f32,
            (target.y - tool[1]) as f32,
            (target.z - tool[2]) as f32,
        ]])
        .with_origins([[tool[0] as f32, tool[1] as f32, tool[2] as f32]]),
    )?;
    let points: Vec<[f32; 3]> = tool
        .chunks(3)
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    rec.log(
        format!("{root}/gripper_points"),
        &rerun::Points3D::new(points).with_radii([0.006]),
    )?;
    if let Some(p) = s.object_position {
        rec.log(
            format!("{root}/object_inferred"),
            &rerun::Points3D::new([[p.x as f32, p.y as f32, p.z as f32]]).with_radii([0.012]),
        )?;
    }
    let u = &s.control;
    for (label, value) in [
        ("omega_x", u.omega.x),
        ("omega_y", u.omega.y),
        ("omega_z", u.omega.z),
        ("v_x", u.v.x),
        ("v_y", u.v.y),
        ("v_z", u.v.z),
        ("gripper", u.g),
    ] {
        rec.log(
            format!("{root}/control/{label}"),
            &rerun::Scalars::new([value]),
        )?;
    }
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        rec.log(
            format!("{root}/labels/p_t/{axis}"),
            &rerun::Scalars::new([tool[k]]),
        )?;
    }
    Ok(())
}

/// Logs a whole episode file.
pub fn log_episode(rec: &rerun::RecordingStream, file: &EpisodeFile) -> anyhow::Result<()> {
    let name = file.path.file_stem().map_or_else(
        || "episode".to_owned(),
        |s| s.to_string_lossy().into_owned(),
    );
    rec.log_static(
        format!("episodes/{name}/outcome"),
        &rerun::TextDocument::new(format!(
            "{} {} seed {}: {} ({})",
            file.header.task,
            file.header.split,
            file.header.seed,
            if file.outcome.success {
                "success"
            } else {
                "failure"
            },
            file.outcome.detail
        )),
    )?;
    for s in &file.samples {
        log_sample(rec, &name, s)?;
    }
    Ok(())
}

/// Show episodes (a file, or every episode of a dataset directory) in Rerun.
#[derive(clap::Args)]
pub struct ViewCli {
    /// An episode file or a dataset directory.
    pub path: std::path::PathBuf,
    /// spawn (a native viewer), save:OUT.rrd, connect:HOST:PORT or web (the web viewer,
    /// served on loopback).
    #[arg(long, default_value = "spawn")]
    pub rerun: RerunTarget,
}

impl ViewCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self { path, rerun } = self;
        let files = if path.is_dir() {
            let mut v: Vec<_> = std::fs::read_dir(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            v.sort();
            v
        } else {
            vec![path.clone()]
        };
        if files.is_empty() {
            anyhow::bail!("{} holds no episode files (*.mcap)", path.display());
        }
        let rec = open(&rerun, "vril")?;
        for f in &files {
            let episode = vril_learn::episode::read_episode(f)?;
            log_episode(&rec, &episode)?;
        }
        rec.flush_blocking()?;
        println!("{} episode(s) sent to Rerun ({rerun:?})", files.len());
        linger(Some(&rerun));
        Ok(())
    }
}
