//! Capture stamps: integer nanoseconds since the Unix epoch, as ROS 2 `builtin_interfaces/Time`.

use serde::{Deserialize, Serialize};

/// A capture stamp in nanoseconds since the epoch (exact; converts to seconds for arithmetic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Stamp(pub i64);

impl Stamp {
    /// A stamp from seconds since the epoch (rounded to the nanosecond).
    pub fn from_secs(secs: f64) -> Self {
        Stamp((secs * 1e9).round() as i64)
    }

    /// A stamp from a ROS 2 `builtin_interfaces/Time` (sec, nanosec).
    pub fn from_ros(sec: i32, nanosec: u32) -> Self {
        Stamp(sec as i64 * 1_000_000_000 + nanosec as i64)
    }

    /// The ROS 2 `builtin_interfaces/Time` (sec, nanosec) of this stamp.
    pub fn to_ros(self) -> (i32, u32) {
        (self.0.div_euclid(1_000_000_000) as i32, self.0.rem_euclid(1_000_000_000) as u32)
    }

    /// Seconds since the epoch.
    pub fn secs(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Signed difference `self - other` in seconds.
    pub fn secs_since(self, other: Stamp) -> f64 {
        (self.0 - other.0) as f64 * 1e-9
    }
}

impl std::fmt::Display for Stamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.6}", self.secs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_round_trip_including_negative() {
        for ns in [0i64, 1, 999_999_999, 1_341_841_278_842_700_000, -1, -1_500_000_000] {
            let (s, n) = Stamp(ns).to_ros();
            assert_eq!(Stamp::from_ros(s, n), Stamp(ns));
        }
    }
}
