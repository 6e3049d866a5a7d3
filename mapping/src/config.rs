//! `spectramap.toml`: one section per stage, each the `*Config` struct kept next to the code
//! that uses it, with one copy of every default (in its `Default` impl).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

mod docs {
    include!(concat!(env!("OUT_DIR"), "/config_docs.rs"));
}

/// Settings of the pipeline driver itself: the `[pipeline]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Frames decoded and synchronised ahead of the one being processed (bounded memory). Default 4.
    pub prefetch_frames: usize,
    /// Compensate the rig's motion across the thermal/UV skew with the constant-velocity model. Default true.
    pub motion_compensation: bool,
    /// Run fusion, tracking and integration in threads of their own, overlapped (the same map and
    /// trajectory bit for bit as one after another, only sooner). Default true.
    pub overlap_stages: bool,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig { prefetch_frames: 4, motion_compensation: true, overlap_stages: true }
    }
}

/// The whole configuration: every stage's section.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpectramapConfig {
    /// Topic names of the rig's streams in a ROS 2 bag.
    pub topics: sensors::log::Topics,
    /// Pairing of RGB-D, thermal and UV frames in time.
    pub sync: sensors::sync::SyncConfig,
    /// Cross-spectral alignment, fusion and highlighting of one frame.
    pub fusion: registration::fusion::FusionConfig,
    /// ICP odometry against the local map.
    pub odometry: registration::odometry::OdometryConfig,
    /// The voxel map and its integration.
    pub map: maps::MapConfig,
    /// Queries for contamination, heat and coverage.
    pub query: maps::query::QueryConfig,
    /// The pipeline driver.
    pub pipeline: PipelineConfig,
}

impl SpectramapConfig {
    /// Reads and validates a `spectramap.toml`; errors name the file and the field.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read the config", path.display()))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> anyhow::Result<Self> {
        let cfg: SpectramapConfig = toml::from_str(text).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
        cfg.validate().with_context(|| format!("{file}: invalid configuration"))?;
        Ok(cfg)
    }

    /// Checks every section's values.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.fusion.validate()?;
        self.odometry.validate()?;
        self.map.validate()?;
        self.query.validate()?;
        if self.pipeline.prefetch_frames == 0 || self.pipeline.prefetch_frames > 256 {
            anyhow::bail!("field `pipeline.prefetch_frames`: {} is not in 1..=256", self.pipeline.prefetch_frames);
        }
        Ok(())
    }

    /// The configuration as TOML text (what a map records as "the config used").
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the configuration always serialises")
    }

    /// The configuration as TOML with every field's documentation as a comment above it.
    pub fn documented_toml(&self) -> String {
        let table: toml::Table = toml::from_str(&self.to_toml()).expect("own TOML reparses");
        let docs: BTreeMap<&str, &str> = docs::CONFIG_DOCS.iter().copied().collect();
        crate::toml_doc::documented_toml(&table, &docs, HEADER).0
    }
}

const HEADER: &str = "spectramap.toml: the configuration of `spectramap build` (and fuse, odometry, query).\n\
Every field is optional; a missing field takes the default shown here. Units: metres, kelvin, seconds.";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_documented_field_by_field_and_parses_back() {
        let cfg = SpectramapConfig::default();
        let table: toml::Table = toml::from_str(&cfg.to_toml()).expect("toml");
        let docs: BTreeMap<&str, &str> = docs::CONFIG_DOCS.iter().copied().filter(|(_, d)| !d.is_empty()).collect();
        let (text, missing) = crate::toml_doc::documented_toml(&table, &docs, HEADER);
        assert!(missing.is_empty(), "fields without a doc comment: {missing:?}");
        let back = SpectramapConfig::from_toml_str(&text, "default.toml").expect("reparses");
        assert_eq!(back, cfg);
    }

    #[test]
    fn unknown_and_wrong_typed_fields_are_named() {
        let e = SpectramapConfig::from_toml_str("[map]\nvoxel_size = 0.02\n", "s.toml").unwrap_err().to_string();
        assert!(e.contains("s.toml") && e.contains("voxel_size"), "{e}");
        let e = SpectramapConfig::from_toml_str("[map]\nvoxel_size_m = \"big\"\n", "s.toml").unwrap_err().to_string();
        assert!(e.contains("voxel_size_m"), "{e}");
        let e = format!("{:#}", SpectramapConfig::from_toml_str("[map]\nvoxel_size_m = -1.0\n", "s.toml").unwrap_err());
        assert!(e.contains("voxel_size_m"), "{e}");
    }
}
