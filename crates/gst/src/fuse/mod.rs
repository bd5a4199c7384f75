//! The `thermovisfuse` element.
//!
//! Pads:
//! - sink `color`: `video/x-raw`, RGB, BGR, RGBx, BGRx, xRGB, xBGR, RGBA, BGRA, ARGB or ABGR
//!   (alpha ignored); put `videoconvert` upstream for anything else.
//! - sink `thermal`: `video/x-raw`, GRAY8 or GRAY16_LE (the contract's 8- or 16-bit thermal).
//! - src `mask`: `video/x-raw,format=GRAY8`, colour size: the method's mask, 0 or 255.
//! - src `video`: `video/x-raw,format=RGB`, colour size: the colour frame with the people hidden
//!   as `privacy` says (unchanged for `none`).
//! - src `tracks`: `application/x-json`, one buffer per frame holding one JSON line
//!   `{"frame": N, "pts": NS, "objects": [{"id", "bbox", "disparity_px", "state"}]}`.
//!
//! All outputs carry the colour buffer's timestamps and the colour pad's segment. The three
//! outputs of a pair are pushed one after the other from one streaming thread, so, as after a
//! demuxer, put a `queue` after each linked src pad (a sink prerolling on one would otherwise
//! block the others). Unlinked src pads are fine.
//!
//! Pairing: buffers are paired by running time; a colour and a thermal buffer pair when their
//! running times differ by at most `tolerance` ns. The older of two unpaired heads is dropped
//! and counted (`dropped-color`, `dropped-thermal`), so dropped frames and different frame
//! rates pair correctly as long as `tolerance` is under half the faster stream's frame period.
//! A pad that runs ahead waits (at most [`imp::MAX_QUEUE`] buffers queued) for the other.
//! Once one pad is at EOS the other's buffers have no partner: they are dropped and the
//! element answers EOS upstream. At EOS on both pads the element posts an element message
//! `thermovisfuse-stats` (pairs, dropped-color, dropped-thermal) and pushes EOS on every src
//! pad; if no pair at all was made it posts an error naming the pad that had no buffers.
//!
//! Training: the first `train-frames` pairs are held back (nothing is output meanwhile); then
//! the models are trained on them and all of them are processed and pushed, so every input
//! pair produces output, as `thermovis segment` does. This delays the start of the stream by
//! `train-frames` frames; downstream sinks with `sync=true` on a live pipeline may drop that
//! first burst as late.
//!
//! Caps changes: a change of format or frame rate at the same size is followed; a change of
//! size once frames have arrived is an error on the bus (the models are trained for one size
//! and a calibration fits one size pair): restart the pipeline to re-train.
//!
//! Errors (unreadable calibration or config, sizes that do not fit the calibration, a
//! processing error) are posted on the bus with `GST_ELEMENT_ERROR` and stop the stream.

use gst::glib;
use gst::prelude::*;

pub mod imp;

glib::wrapper! {
    pub struct ThermovisFuse(ObjectSubclass<imp::ThermovisFuse>) @extends gst::Element, gst::Object;
}

/// The `method` property.
#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum, Default)]
#[repr(u32)]
#[enum_type(name = "GstThermovisMethod")]
pub enum MethodProp {
    #[default]
    #[enum_value(
        name = "Fused: the paper's system (blob homographies, Algorithm 2)",
        nick = "fused"
    )]
    Fused = 0,
    #[enum_value(name = "Colour codebook only", nick = "color")]
    Color = 1,
    #[enum_value(name = "Thermal model only, warped per object", nick = "thermal")]
    Thermal = 2,
    #[enum_value(name = "One global homography (image warping baseline)", nick = "warp")]
    Warp = 3,
}

impl MethodProp {
    pub fn method(self) -> thermovis::fuse::Method {
        use thermovis::fuse::Method;
        match self {
            MethodProp::Fused => Method::Fused,
            MethodProp::Color => Method::Color,
            MethodProp::Thermal => Method::Thermal,
            MethodProp::Warp => Method::Warp,
        }
    }
}

/// The `privacy` property.
#[derive(Debug, Eq, PartialEq, Ord, PartialOrd, Hash, Clone, Copy, glib::Enum, Default)]
#[repr(u32)]
#[enum_type(name = "GstThermovisPrivacy")]
pub enum PrivacyProp {
    #[default]
    #[enum_value(
        name = "None: the video pad carries the colour frames unchanged",
        nick = "none"
    )]
    None = 0,
    #[enum_value(name = "Fill people with a solid red", nick = "fill")]
    Fill = 1,
    #[enum_value(
        name = "Remove people (paint the background model over them)",
        nick = "remove"
    )]
    Remove = 2,
    #[enum_value(name = "Blur people (box blur radius 8, three passes)", nick = "blur")]
    Blur = 3,
    #[enum_value(name = "Pixelate people (12 px blocks)", nick = "pixelate")]
    Pixelate = 4,
}

impl PrivacyProp {
    pub fn choice(self) -> crate::fuser::PrivacyChoice {
        use crate::fuser::PrivacyChoice;
        match self {
            PrivacyProp::None => PrivacyChoice::None,
            PrivacyProp::Fill => PrivacyChoice::Fill,
            PrivacyProp::Remove => PrivacyChoice::Remove,
            PrivacyProp::Blur => PrivacyChoice::Blur,
            PrivacyProp::Pixelate => PrivacyChoice::Pixelate,
        }
    }
}

pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    gst::Element::register(
        Some(plugin),
        "thermovisfuse",
        gst::Rank::NONE,
        ThermovisFuse::static_type(),
    )
}
