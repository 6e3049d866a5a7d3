//! Exports people can look at: binary PLY of voxel centroids (CloudCompare, Open3D), MCAP with
//! Foxglove messages, and a CSV of regions for reports.

pub mod csv;
pub mod mcap;
pub mod ply;

pub use self::csv::write_regions_csv;
pub use self::mcap::write_mcap;
pub use self::ply::write_ply;
