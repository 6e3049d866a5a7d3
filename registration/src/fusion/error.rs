//! Errors of one-frame fusion.

/// What can go wrong when fusing a frame.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// An image's size differs from the rig's camera (or the depth from the colour image).
    #[error("{image} image is {got_w}x{got_h} but the rig's {camera} camera is {want_w}x{want_h}")]
    SizeMismatch {
        /// Which image (`colour`, `depth`, `thermal`, `uv`).
        image: &'static str,
        /// Which rig camera it must match.
        camera: &'static str,
        /// Image width, pixels.
        got_w: u32,
        /// Image height, pixels.
        got_h: u32,
        /// Camera width, pixels.
        want_w: u32,
        /// Camera height, pixels.
        want_h: u32,
    },
    /// A value of the `[fusion]` config is out of range.
    #[error("config field `{field}`: {reason}")]
    Config {
        /// Field, e.g. `fusion.normal_step_px`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result alias of the fusion module.
pub type Result<T> = std::result::Result<T, FusionError>;
