//! GStreamer plugin `thermovis`: the element `thermovisfuse`, which runs the paper's two-tier
//! fusion pipeline (Zhao & Cheung 2012, §6; `thermovis::fuse::Pipeline`) on a colour and a
//! thermal stream paired by timestamp, and outputs the fused mask, the privacy-rendered colour
//! video and the tracks as JSON lines. See [`fuse`] for pads, properties and behaviour.

use gst::glib;

pub mod fuse;
pub mod fuser;

fn plugin_init(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    fuse::register(plugin)
}

gst::plugin_define!(
    thermovis,
    env!("CARGO_PKG_DESCRIPTION"),
    plugin_init,
    env!("CARGO_PKG_VERSION"),
    // GStreamer's spelling of the MIT licence (the workspace is MIT OR Apache-2.0).
    "MIT/X11",
    env!("CARGO_PKG_NAME"),
    env!("CARGO_PKG_NAME"),
    env!("CARGO_PKG_REPOSITORY")
);
