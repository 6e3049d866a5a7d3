//! The voxel map: a hash of sparse 8^3 blocks over a regular grid in the world frame, and the
//! metadata a map file carries. Storage only; [`crate::integrate`] writes into it.

use sensors::Stamp;
use serde::{Deserialize, Serialize};

use crate::block::{block_of, local_index, voxel_of, Block, BlockIndex, VoxelIndex};
use crate::error::{MapError, Result};
use crate::hash::KeyMap;
use crate::voxel::Voxel;

/// Settings of the map and its integration: the `[map]` section of `spectramap.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapConfig {
    /// Voxel edge length, metres. Default 0.01.
    pub voxel_size_m: f32,
    /// Points farther than this from the RGB camera are not integrated, metres. Default 6.0.
    pub max_depth_m: f32,
    /// Time constant of the recency-weighted temperature mean, seconds (hand prints cool within minutes). Default 60.0.
    pub recency_time_constant_s: f32,
    /// Fraction of a voxel's observed points in one frame that must be flagged HOT / UV_HIGHLIGHT for that frame to count as hot / highlighted. Default 0.5.
    pub vote_fraction: f32,
    /// The world's "up" direction in the world frame (unit vector), used to tell floors from walls. Default [0, -1, 0] (ROS optical frame of a level first camera: y down).
    pub up: [f32; 3],
    /// A point's UV observation is not counted (neither observed nor highlighted) when the angle
    /// between its surface normal and the RGB camera's viewing ray exceeds this, degrees; 90
    /// keeps every view, points without a normal are always kept. At 70 degrees a pixel's
    /// footprint on the surface is 2.9 times as long as head-on, and a depth or registration
    /// error moves the UV sample 2.7 times as far along the surface (tan 70): glancing views
    /// smear a stain's highlight past its edge. Default 90.0 (off): on the simulated toilet walk
    /// a limit of 80 or less leaves parts of the drip on the bowl's curve with too few views
    /// (docs/regions.md, session 7).
    pub max_uv_incidence_deg: f32,
    /// The same limit for a point's thermal observation, degrees (emissivity, hence the apparent
    /// temperature, falls at glancing angles). Default 70.0.
    pub max_thermal_incidence_deg: f32,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            voxel_size_m: 0.01,
            max_depth_m: 6.0,
            recency_time_constant_s: 60.0,
            vote_fraction: 0.5,
            up: [0.0, -1.0, 0.0],
            max_uv_incidence_deg: 90.0,
            max_thermal_incidence_deg: 70.0,
        }
    }
}

impl MapConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| Err(MapError::BadConfig { field: format!("map.{field}"), reason });
        if !(self.voxel_size_m.is_finite() && self.voxel_size_m >= 1e-4 && self.voxel_size_m <= 10.0) {
            return bad("voxel_size_m", format!("{} is not in [0.0001, 10] metres", self.voxel_size_m));
        }
        if !(self.max_depth_m > 0.0) {
            return bad("max_depth_m", format!("{} must be positive", self.max_depth_m));
        }
        if !(self.recency_time_constant_s > 0.0 && self.recency_time_constant_s.is_finite()) {
            return bad("recency_time_constant_s", format!("{} must be positive", self.recency_time_constant_s));
        }
        if !(self.vote_fraction > 0.0 && self.vote_fraction <= 1.0) {
            return bad("vote_fraction", format!("{} is not in (0, 1]", self.vote_fraction));
        }
        for (field, deg) in
            [("max_uv_incidence_deg", self.max_uv_incidence_deg), ("max_thermal_incidence_deg", self.max_thermal_incidence_deg)]
        {
            if !(deg > 0.0 && deg <= 90.0) {
                return bad(field, format!("{deg} is not in (0, 90] degrees"));
            }
        }
        let n = (self.up.iter().map(|c| c * c).sum::<f32>()).sqrt();
        if !(n.is_finite() && (n - 1.0).abs() < 1e-3) {
            return bad("up", format!("{:?} is not a unit vector", self.up));
        }
        Ok(())
    }
}

/// What a map file says about the map beyond its voxels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMeta {
    /// Voxel edge length, metres.
    pub voxel_size_m: f32,
    /// World "up" direction (unit, world frame).
    pub up: [f32; 3],
    /// Stamp that voxel times are relative to (the first integrated frame's), nanoseconds; None before any frame.
    pub start_stamp_ns: Option<i64>,
    /// Frames integrated so far.
    pub frames_integrated: u64,
    /// The rig the map was built with (its JSON document), if known.
    pub rig: Option<serde_json::Value>,
    /// Content hash of the source log (hex), if known.
    pub source_hash: Option<String>,
    /// The configuration used (TOML text), if known.
    pub config_toml: Option<String>,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix_s: i64,
    /// The settings integration used.
    pub config: MapConfig,
}

/// A sparse multispectral voxel map in the world frame (the first RGB camera frame unless a pose says otherwise).
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelMap {
    pub(crate) meta: MapMeta,
    pub(crate) keys: Vec<BlockIndex>,
    pub(crate) blocks: Vec<Block>,
    pub(crate) index: KeyMap<BlockIndex, u32>,
}

impl VoxelMap {
    /// An empty map with these settings (validated).
    pub fn new(config: MapConfig) -> Result<Self> {
        config.validate()?;
        let created = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
        Ok(VoxelMap {
            meta: MapMeta {
                voxel_size_m: config.voxel_size_m,
                up: config.up,
                start_stamp_ns: None,
                frames_integrated: 0,
                rig: None,
                source_hash: None,
                config_toml: None,
                created_unix_s: created,
                config,
            },
            keys: Vec::new(),
            blocks: Vec::new(),
            index: KeyMap::default(),
        })
    }

    /// The map's metadata.
    pub fn meta(&self) -> &MapMeta {
        &self.meta
    }

    /// Mutable metadata (to record the rig, the source hash and the config text).
    pub fn meta_mut(&mut self) -> &mut MapMeta {
        &mut self.meta
    }

    /// Voxel edge length, metres.
    pub fn voxel_size(&self) -> f32 {
        self.meta.voxel_size_m
    }

    /// Seconds since the map's start for `stamp` (0 before any frame).
    pub fn seconds_since_start(&self, stamp: Stamp) -> f64 {
        self.meta.start_stamp_ns.map(|s| stamp.secs_since(Stamp(s))).unwrap_or(0.0)
    }

    /// Number of occupied voxels.
    pub fn len(&self) -> usize {
        self.blocks.iter().map(|b| b.len()).sum()
    }

    /// Whether the map has no occupied voxel.
    pub fn is_empty(&self) -> bool {
        self.blocks.iter().all(|b| b.is_empty())
    }

    /// Number of allocated blocks.
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// Blocks with their indices, in insertion order.
    pub fn blocks(&self) -> impl Iterator<Item = (BlockIndex, &Block)> + '_ {
        self.keys.iter().copied().zip(self.blocks.iter())
    }

    /// The block at `b`, if allocated.
    pub fn block(&self, b: BlockIndex) -> Option<&Block> {
        self.index.get(&b).map(|&i| &self.blocks[i as usize])
    }

    /// The voxel at `v`, if occupied.
    pub fn voxel(&self, v: VoxelIndex) -> Option<&Voxel> {
        self.block(block_of(v)).and_then(|b| b.get(local_index(v)))
    }

    /// Every occupied voxel with its index.
    pub fn voxels(&self) -> impl Iterator<Item = (VoxelIndex, &Voxel)> + '_ {
        self.blocks().flat_map(|(k, b)| b.iter().map(move |(l, v)| (voxel_of(k, l), v)))
    }

    /// Indices of the voxels for which `keep` holds, scanning blocks in parallel (rayon), in block order.
    pub fn select(&self, keep: impl Fn(&Voxel) -> bool + Sync) -> Vec<VoxelIndex> {
        use rayon::prelude::*;
        self.keys
            .par_iter()
            .zip(self.blocks.par_iter())
            .fold(Vec::new, |mut out, (k, b)| {
                out.extend(b.iter().filter(|(_, v)| keep(v)).map(|(l, _)| voxel_of(*k, l)));
                out
            })
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            })
    }

    /// World position of the centre of voxel `v`, metres.
    pub fn voxel_center(&self, v: VoxelIndex) -> [f32; 3] {
        let s = self.voxel_size();
        v.map(|c| (c as f32 + 0.5) * s)
    }

    /// World position of the mean of the points that fell into voxel `v`, metres.
    pub fn centroid(&self, v: VoxelIndex, voxel: &Voxel) -> [f32; 3] {
        let s = self.voxel_size();
        let o = voxel.centroid_offset();
        [(v[0] as f32 + o[0]) * s, (v[1] as f32 + o[1]) * s, (v[2] as f32 + o[2]) * s]
    }

    /// The voxel containing world point `p` (metres).
    pub fn voxel_index_of(&self, p: [f32; 3]) -> VoxelIndex {
        let inv = 1.0 / self.voxel_size();
        p.map(|c| (c * inv).floor() as i32)
    }

    /// The index of block `b`, allocating it (empty) when missing.
    pub(crate) fn block_slot(&mut self, b: BlockIndex) -> usize {
        if let Some(&i) = self.index.get(&b) {
            return i as usize;
        }
        let i = self.blocks.len();
        if self.blocks.len() == self.blocks.capacity() {
            // Grow by a quarter rather than doubling: the block table is part of every voxel's memory cost.
            let more = self.blocks.len() / 4 + 64;
            self.blocks.reserve_exact(more);
            self.keys.reserve_exact(more);
        }
        self.blocks.push(Block::default());
        self.keys.push(b);
        self.index.insert(b, i as u32);
        i
    }

    /// Adds a whole block (used by the loader); an existing block at the same index is replaced.
    pub(crate) fn insert_block(&mut self, b: BlockIndex, block: Block) {
        let i = self.block_slot(b);
        self.blocks[i] = block;
    }

    /// Bytes of memory the map holds: voxels (allocated exactly), masks, block table and hash index (their capacity, not length).
    pub fn memory_bytes(&self) -> usize {
        let voxels: usize = self.blocks.iter().map(|b| b.voxels.len() * std::mem::size_of::<Voxel>()).sum();
        let blocks = self.blocks.capacity() * std::mem::size_of::<Block>();
        let keys = self.keys.capacity() * std::mem::size_of::<BlockIndex>();
        // hashbrown: one control byte plus the (key, value) slot per bucket; buckets = capacity * 8/7 rounded to a power of two.
        let buckets = if self.index.capacity() == 0 { 0 } else { (self.index.capacity() * 8 / 7).next_power_of_two() };
        let index = buckets * (std::mem::size_of::<(BlockIndex, u32)>() + 1);
        voxels + blocks + keys + index + std::mem::size_of::<Self>()
    }
}
