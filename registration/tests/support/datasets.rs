//! Test/bench/example helper: the real RGB-D sequences in `shared/data`, read into fused clouds
//! (through `rgbd::cloud_from_rgbd`) with their ground-truth trajectories.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use registration::FusedCloud;
use sensors::{PinholeCamera, Stamp, Trajectory};

#[path = "rgbd.rs"]
mod rgbd;

#[path = "frame_folder.rs"]
mod frame_folder;

/// A sequence of RGB-D frames on disk with ground truth.
pub struct Sequence {
    /// Dataset name.
    pub name: String,
    /// Camera of depth and colour.
    pub camera: PinholeCamera,
    /// Depth PNG path, colour path (None: depth only) and stamp of each frame.
    pub frames: Vec<(PathBuf, Option<PathBuf>, Stamp)>,
    /// Depth units per metre.
    pub depth_per_m: f32,
    /// Ground truth, world_from_rgb.
    pub ground_truth: Trajectory,
    /// Normals as the fuser computes them (step px, largest relative depth jump) instead of
    /// `rgbd`'s wider central differences: for frames exported from the fusion.
    pub fusion_normals: Option<(usize, f32)>,
    /// A radial depth correction for diagnostics: each depth times `1 + k·r²`, r the pixel's
    /// distance from the principal point over the focal length (0: none).
    pub depth_radial_k: f32,
}

/// The 7-Scenes redkitchen subset (depth only: its colour is not registered to depth).
pub fn seven_scenes(dir: &Path, max_frames: usize) -> Result<Sequence, String> {
    let camera = PinholeCamera::ideal(640, 480, 585.0, 585.0, 320.0, 240.0);
    let mut frames = Vec::new();
    let mut gt = Trajectory::default();
    for i in 0..max_frames {
        let depth = dir.join(format!("frame-{i:06}.depth.png"));
        let pose = dir.join(format!("frame-{i:06}.pose.txt"));
        if !depth.exists() {
            break;
        }
        let text = std::fs::read_to_string(&pose).map_err(|e| format!("{}: {e}", pose.display()))?;
        let v: Vec<f64> =
            text.split_whitespace().map(|t| t.parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("{}: {e}", pose.display()))?;
        if v.len() < 16 {
            return Err(format!("{}: expected 16 numbers, got {}", pose.display(), v.len()));
        }
        let m = Matrix4::from_row_slice(&v[..16]);
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
        let stamp = Stamp::from_secs(i as f64 / 30.0);
        gt.push(stamp, Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot));
        frames.push((depth, None, stamp));
    }
    if frames.is_empty() {
        return Err(format!("{}: no frame-000000.depth.png", dir.display()));
    }
    Ok(Sequence {
        name: "7scenes_tsdf_demo".into(),
        camera,
        frames,
        depth_per_m: 1000.0,
        ground_truth: gt,
        fusion_normals: None,
        depth_radial_k: 0.0,
    })
}

/// The TUM fr3/cabinet keyframes of cube_slam (colour registered to depth; 0.67 s apart).
pub fn tum_cubeslam(dir: &Path, max_frames: usize) -> Result<Sequence, String> {
    let camera = PinholeCamera::ideal(640, 480, 535.4, 539.2, 320.1, 247.6);
    let gt_path = dir.join("truth_cam_poses.txt");
    let gt = Trajectory::load(&gt_path).map_err(|e| e.to_string())?;
    let (frames, truth) =
        frames_along(&gt, max_frames, |i| (dir.join(format!("depth/{i:04}_depth_raw.png")), dir.join(format!("rgb/{i:04}_rgb_raw.jpg"))))?;
    Ok(Sequence {
        name: "tum_fr3_cabinet_cubeslam".into(),
        camera,
        frames,
        depth_per_m: 5000.0,
        ground_truth: truth,
        fusion_normals: None,
        depth_radial_k: 0.0,
    })
}

/// A frame folder (`frame_folder`'s layout, e.g. a simulated walk written by
/// `trace_sim_odometry --export-frames DIR`): undistorted depth and colour with true poses.
pub fn folder(dir: &Path, max_frames: usize) -> Result<Sequence, String> {
    let camera = frame_folder::read_camera(dir)?;
    let gt_path = dir.join("groundtruth.tum");
    let gt = Trajectory::load(&gt_path).map_err(|e| format!("{}: {e}", gt_path.display()))?;
    let (frames, truth) = frames_along(&gt, max_frames, |i| (dir.join(format!("depth/{i:06}.png")), dir.join(format!("rgb/{i:06}.png"))))?;
    if frames.is_empty() {
        return Err(format!("{}: no frames", gt_path.display()));
    }
    let name = dir.file_name().map_or_else(|| "folder".to_string(), |n| n.to_string_lossy().into_owned());
    let fusion = registration::fusion::FusionConfig::default();
    let fusion_normals = Some((fusion.normal_step_px, fusion.normal_max_jump_rel));
    Ok(Sequence { name, camera, frames, depth_per_m: frame_folder::DEPTH_PER_M, ground_truth: truth, fusion_normals, depth_radial_k: 0.0 })
}

/// The frames of the first `max_frames` poses of `gt`, frame `i`'s depth and colour at `paths(i)`,
/// with those poses; an error names the first depth image that is missing.
fn frames_along(
    gt: &Trajectory,
    max_frames: usize,
    paths: impl Fn(usize) -> (PathBuf, PathBuf),
) -> Result<(Vec<(PathBuf, Option<PathBuf>, Stamp)>, Trajectory), String> {
    let mut frames = Vec::new();
    let mut truth = Trajectory::default();
    for (i, (s, p)) in gt.stamps.iter().zip(&gt.world_from_rgb).enumerate().take(max_frames) {
        let (depth, rgb) = paths(i);
        if !depth.exists() {
            return Err(format!("{} is missing", depth.display()));
        }
        frames.push((depth, Some(rgb), *s));
        truth.push(*s, *p);
    }
    Ok((frames, truth))
}

impl Sequence {
    /// Loads frame `i` as a fused cloud.
    pub fn cloud(&self, lut: &sensors::UndistortLut, i: usize) -> Result<FusedCloud, String> {
        let (dpath, cpath, stamp) = &self.frames[i];
        let d = image::open(dpath).map_err(|e| format!("{}: {e}", dpath.display()))?.into_luma16();
        if d.width() != self.camera.width || d.height() != self.camera.height {
            return Err(format!("{}: {}x{} is not the camera's size", dpath.display(), d.width(), d.height()));
        }
        let mut depth: Vec<f32> = d.as_raw().iter().map(|&v| v as f32 / self.depth_per_m).collect();
        if self.depth_radial_k != 0.0 {
            let c = &self.camera;
            for (i, z) in depth.iter_mut().enumerate() {
                let (u, v) = ((i % c.width as usize) as f64, (i / c.width as usize) as f64);
                let r2 = ((u - c.cx) / c.fx).powi(2) + ((v - c.cy) / c.fy).powi(2);
                *z *= 1.0 + self.depth_radial_k * r2 as f32;
            }
        }
        let rgb: Option<Vec<[u8; 3]>> = match cpath {
            Some(c) => {
                let img = image::open(c).map_err(|e| format!("{}: {e}", c.display()))?.into_rgb8();
                Some(img.pixels().map(|p| p.0).collect())
            }
            None => None,
        };
        let mut cloud = rgbd::cloud_from_rgbd(lut, &depth, rgb.as_deref(), *stamp);
        if let Some((step, jump)) = self.fusion_normals {
            rgbd::with_fusion_normals(&mut cloud, step, jump);
        }
        Ok(cloud)
    }
}
