//! Typed frames of the rig: colour, depth, thermal and UV images, each with its capture stamp.

use crate::stamp::Stamp;

/// A row-major image of `T` pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels, row-major, `width * height` of them.
    pub data: Vec<T>,
}

impl<T: Clone> Image<T> {
    /// An image filled with `value`.
    pub fn filled(width: u32, height: u32, value: T) -> Self {
        Image { width, height, data: vec![value; width as usize * height as usize] }
    }
}

impl<T> Image<T> {
    /// Wraps `data`; `None` if its length is not `width * height`.
    pub fn from_vec(width: u32, height: u32, data: Vec<T>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Image { width, height, data })
    }

    /// The pixel at column `u`, row `v` (panics out of range; use [`Self::get`] on untrusted input).
    #[inline]
    pub fn at(&self, u: usize, v: usize) -> &T {
        &self.data[v * self.width as usize + u]
    }

    /// The pixel at column `u`, row `v`, or `None` outside the image.
    #[inline]
    pub fn get(&self, u: usize, v: usize) -> Option<&T> {
        (u < self.width as usize && v < self.height as usize).then(|| &self.data[v * self.width as usize + u])
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the image has no pixels.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl Image<f32> {
    /// Bilinear sample at sub-pixel (u, v) with pixel centres at integers; `None` outside the
    /// image or where any of the four neighbours is NaN.
    #[inline]
    pub fn bilinear(&self, u: f32, v: f32) -> Option<f32> {
        let (w, h) = (self.width as usize, self.height as usize);
        if !(u >= 0.0 && v >= 0.0) || u > (w - 1) as f32 || v > (h - 1) as f32 {
            return None;
        }
        let (u0, v0) = (u.floor() as usize, v.floor() as usize);
        let (u1, v1) = ((u0 + 1).min(w - 1), (v0 + 1).min(h - 1));
        let (a, b) = (u - u0 as f32, v - v0 as f32);
        let row0 = v0 * w;
        let row1 = v1 * w;
        let s = (1.0 - a) * (1.0 - b) * self.data[row0 + u0]
            + a * (1.0 - b) * self.data[row0 + u1]
            + (1.0 - a) * b * self.data[row1 + u0]
            + a * b * self.data[row1 + u1];
        s.is_finite().then_some(s)
    }
}

/// A colour frame: 8-bit RGB pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorFrame {
    /// Capture stamp.
    pub stamp: Stamp,
    /// RGB pixels.
    pub image: Image<[u8; 3]>,
}

/// A depth frame aligned to the colour camera: metres along the optical axis, 0 or NaN where
/// there is no depth.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// Capture stamp.
    pub stamp: Stamp,
    /// Depth in metres.
    pub image: Image<f32>,
}

impl DepthFrame {
    /// Whether a depth value counts as a measurement (finite and positive).
    #[inline]
    pub fn is_valid(z: f32) -> bool {
        z.is_finite() && z > 0.0
    }

    /// Number of pixels with valid depth.
    pub fn valid_count(&self) -> usize {
        self.image.data.iter().filter(|&&z| Self::is_valid(z)).count()
    }
}

/// A radiometric thermal frame in kelvin (NaN where the sensor gave no reading).
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalFrame {
    /// Capture stamp.
    pub stamp: Stamp,
    /// Temperature in kelvin.
    pub kelvin: Image<f32>,
}

/// A UV frame: intensity in the sensor's own units (mono8 0-255 or mono16 0-65535 counts).
#[derive(Debug, Clone, PartialEq)]
pub struct UvFrame {
    /// Capture stamp.
    pub stamp: Stamp,
    /// Intensity in sensor counts.
    pub intensity: Image<f32>,
}

/// A colour frame and the depth frame aligned to it, captured together.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdFrame {
    /// The colour frame (its stamp is the RGB-D frame's stamp).
    pub color: ColorFrame,
    /// The aligned depth frame.
    pub depth: DepthFrame,
}

impl RgbdFrame {
    /// The RGB-D frame's stamp (the colour frame's).
    pub fn stamp(&self) -> Stamp {
        self.color.stamp
    }
}

/// One message of the rig, as a log or the simulator yields them in time order.
#[derive(Debug, Clone, PartialEq)]
pub enum SensorMessage {
    /// A colour image.
    Color(ColorFrame),
    /// An aligned depth image.
    Depth(DepthFrame),
    /// A thermal image.
    Thermal(ThermalFrame),
    /// A UV image.
    Uv(UvFrame),
}

impl SensorMessage {
    /// The capture stamp of the message.
    pub fn stamp(&self) -> Stamp {
        match self {
            SensorMessage::Color(f) => f.stamp,
            SensorMessage::Depth(f) => f.stamp,
            SensorMessage::Thermal(f) => f.stamp,
            SensorMessage::Uv(f) => f.stamp,
        }
    }
}

/// An RGB-D frame with the thermal and UV frames the sync paired with it.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncedFrame {
    /// 0-based index of the RGB-D frame in the log.
    pub index: usize,
    /// The RGB-D frame.
    pub rgbd: RgbdFrame,
    /// The nearest thermal frame within the allowed skew, if any.
    pub thermal: Option<ThermalFrame>,
    /// The nearest UV frame within the allowed skew, if any.
    pub uv: Option<UvFrame>,
}

impl SyncedFrame {
    /// Thermal stamp minus RGB-D stamp in seconds, if a thermal frame is paired.
    pub fn thermal_skew(&self) -> Option<f64> {
        self.thermal.as_ref().map(|t| t.stamp.secs_since(self.rgbd.stamp()))
    }

    /// UV stamp minus RGB-D stamp in seconds, if a UV frame is paired.
    pub fn uv_skew(&self) -> Option<f64> {
        self.uv.as_ref().map(|t| t.stamp.secs_since(self.rgbd.stamp()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_interpolates_and_refuses_outside() {
        let img = Image::from_vec(2, 2, vec![0.0, 1.0, 2.0, 3.0]).expect("2x2");
        assert_eq!(img.bilinear(0.5, 0.5), Some(1.5));
        assert_eq!(img.bilinear(1.0, 1.0), Some(3.0));
        assert_eq!(img.bilinear(-0.1, 0.0), None);
        assert_eq!(img.bilinear(1.01, 0.0), None);
    }
}
