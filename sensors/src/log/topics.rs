//! Which topic carries which stream: the `[topics]` section of `spectramap.toml`.

use serde::{Deserialize, Serialize};

use crate::rig::Spectrum;

/// Topic names of the rig's streams in a ROS 2 bag (each remappable).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    /// Colour images (rgb8/bgr8). Default `/camera/color/image_raw`.
    pub color: String,
    /// Depth aligned to colour (16UC1 mm or 32FC1 m). Default `/camera/aligned_depth_to_color/image_raw`.
    pub depth: String,
    /// Radiometric thermal images (mono16 counts). Default `/thermal/image_raw`.
    pub thermal: String,
    /// UV images (mono8/mono16). Default `/uv/image_raw`.
    pub uv: String,
    /// Colour camera intrinsics. Default `/camera/color/camera_info`.
    pub color_info: String,
    /// Depth camera intrinsics. Default `/camera/aligned_depth_to_color/camera_info`.
    pub depth_info: String,
    /// Thermal camera intrinsics. Default `/thermal/camera_info`.
    pub thermal_info: String,
    /// UV camera intrinsics. Default `/uv/camera_info`.
    pub uv_info: String,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            color: "/camera/color/image_raw".into(),
            depth: "/camera/aligned_depth_to_color/image_raw".into(),
            thermal: "/thermal/image_raw".into(),
            uv: "/uv/image_raw".into(),
            color_info: "/camera/color/camera_info".into(),
            depth_info: "/camera/aligned_depth_to_color/camera_info".into(),
            thermal_info: "/thermal/camera_info".into(),
            uv_info: "/uv/camera_info".into(),
        }
    }
}

/// What a topic of the bag carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicRole {
    /// Colour images.
    Color,
    /// Aligned depth images.
    Depth,
    /// Thermal images.
    Thermal,
    /// UV images.
    Uv,
    /// Camera info of a camera (depth shares the RGB camera).
    Info(InfoOf),
}

/// Whose camera info a topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum InfoOf {
    /// The colour camera.
    Color,
    /// The depth stream (aligned to colour).
    Depth,
    /// The thermal camera.
    Thermal,
    /// The UV camera.
    Uv,
}

impl InfoOf {
    /// The rig camera this info describes (depth is aligned to the RGB camera).
    pub fn spectrum(self) -> Spectrum {
        match self {
            InfoOf::Color | InfoOf::Depth => Spectrum::Rgb,
            InfoOf::Thermal => Spectrum::Thermal,
            InfoOf::Uv => Spectrum::Uv,
        }
    }

    /// Short name: `color`, `depth`, `thermal`, `uv`.
    pub fn name(self) -> &'static str {
        match self {
            InfoOf::Color => "color",
            InfoOf::Depth => "depth",
            InfoOf::Thermal => "thermal",
            InfoOf::Uv => "uv",
        }
    }
}

/// Optical frame id of each camera in bags we write.
pub fn frame_id(s: Spectrum) -> &'static str {
    match s {
        Spectrum::Rgb => "rgb_optical_frame",
        Spectrum::Thermal => "thermal_optical_frame",
        Spectrum::Uv => "uv_optical_frame",
    }
}

impl Topics {
    /// The role of `topic`, or `None` for a topic the mapper does not use.
    pub fn role(&self, topic: &str) -> Option<TopicRole> {
        [
            (&self.color, TopicRole::Color),
            (&self.depth, TopicRole::Depth),
            (&self.thermal, TopicRole::Thermal),
            (&self.uv, TopicRole::Uv),
            (&self.color_info, TopicRole::Info(InfoOf::Color)),
            (&self.depth_info, TopicRole::Info(InfoOf::Depth)),
            (&self.thermal_info, TopicRole::Info(InfoOf::Thermal)),
            (&self.uv_info, TopicRole::Info(InfoOf::Uv)),
        ]
        .into_iter()
        .find_map(|(t, r)| (t == topic).then_some(r))
    }

    /// The image topic of a spectrum's camera (colour for RGB).
    pub fn image_topic(&self, s: Spectrum) -> &str {
        match s {
            Spectrum::Rgb => &self.color,
            Spectrum::Thermal => &self.thermal,
            Spectrum::Uv => &self.uv,
        }
    }

    /// The camera-info topic of a spectrum's camera.
    pub fn info_topic(&self, s: Spectrum) -> &str {
        match s {
            Spectrum::Rgb => &self.color_info,
            Spectrum::Thermal => &self.thermal_info,
            Spectrum::Uv => &self.uv_info,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_follow_remapping() {
        let t = Topics { color: "/camera/rgb/image_color".into(), ..Topics::default() };
        assert_eq!(t.role("/camera/rgb/image_color"), Some(TopicRole::Color));
        assert_eq!(t.role("/camera/color/image_raw"), None);
        assert_eq!(t.role("/thermal/camera_info"), Some(TopicRole::Info(InfoOf::Thermal)));
    }

    #[test]
    fn serde_rejects_unknown_keys_and_fills_defaults() {
        let t: Topics = serde_json::from_str(r#"{"uv": "/x"}"#).expect("partial");
        assert_eq!(t.uv, "/x");
        assert_eq!(t.color, Topics::default().color);
        let e = serde_json::from_str::<Topics>(r#"{"colour": "/x"}"#).expect_err("unknown");
        assert!(e.to_string().contains("colour"));
    }
}
