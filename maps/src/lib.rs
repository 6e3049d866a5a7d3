//! # maps
//!
//! The multispectral voxel map: per-voxel geometry, temperature and UV-highlight statistics,
//! its `.smap` file format, queries for contamination, heat and coverage, and exports.
