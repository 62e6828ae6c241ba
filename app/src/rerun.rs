//! Rerun as vril uses it: the SDK (recording streams, their sinks, the viewer's and the
//! web viewer's servers, blueprints) and the archetypes vril logs, under one name.
//!
//! vril builds on `re_sdk` and `re_sdk_types` rather than the `rerun` facade crate: the
//! facade always links Rerun's data-platform client (`re_redap_client`, whose OAuth
//! login goes through ehttp and ureq to rustls on aws-lc-sys, a C library built with
//! cmake), which nothing in vril calls. The files vril writes and the viewers it talks
//! to are the same.

pub use re_sdk::*;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::Color;
pub use re_sdk_types::datatypes::{ChannelDatatype, Quaternion};
