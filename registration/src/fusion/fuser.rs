//! The one-frame fuser: eqs. 1-3 (unproject, map, project), visibility, normals, sampling and
//! eq. 7 highlighting, with every buffer allocated once in [`Fuser::new`].

use nalgebra::Isometry3;
use rayon::prelude::*;
use std::sync::Mutex;
/// Most splat buffers of pass 1 (one per rayon thread).
const MAX_BANDS: usize = 16;
/// RGB rows per parallel task of pass 1.
const PASS_A_ROWS: usize = 16;
/// RGB rows per parallel task of pass 2.
const PASS_B_ROWS: usize = 8;

use sensors::{RgbdFrame, Rig, SyncedFrame, ThermalFrame, UndistortLut, UvFrame};

use super::align::{footprint_row, TargetCamera, MAX_TARGET_PIXELS, NOT_IN_VIEW};
use super::config::FusionConfig;
use super::error::{FusionError, Result};
use super::highlight::{ThresholdPicker, Thresholds};
use super::motion::MotionCompensation;
use super::normals::{normals_row, RowsAround};
use super::simd::{self, Simd};
use super::texels::{self, Texel};
use super::uv_preprocess::UvPreprocessor;
use super::visibility::ZBuffer;
use crate::cloud::{flags, FusedCloud};
use crate::huge_pages::{collapse, span};

/// The images of one frame to fuse: an RGB-D frame and the thermal / UV frames paired with it.
#[derive(Debug, Clone, Copy)]
pub struct FuseInput<'a> {
    /// Colour and aligned depth (the reference).
    pub rgbd: &'a RgbdFrame,
    /// The paired thermal frame, if any.
    pub thermal: Option<&'a ThermalFrame>,
    /// The paired UV frame, if any.
    pub uv: Option<&'a UvFrame>,
}

impl<'a> From<&'a SyncedFrame> for FuseInput<'a> {
    fn from(f: &'a SyncedFrame) -> Self {
        FuseInput { rgbd: &f.rgbd, thermal: f.thermal.as_ref(), uv: f.uv.as_ref() }
    }
}

/// What one call of [`Fuser::fuse`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FusionStats {
    /// RGB pixels (entries of the cloud).
    pub pixels: usize,
    /// Points with valid depth.
    pub with_depth: usize,
    /// Points the thermal camera observed (in view, visible, finite reading).
    pub seen_thermal: usize,
    /// Points in the thermal view but hidden by a nearer surface.
    pub occluded_thermal: usize,
    /// Points in the thermal view, visible, but at a depth edge where the camera's blur mixes a
    /// farther surface into the reading (not observed; `thermal_edge_radius_px`).
    pub mixed_thermal: usize,
    /// Points the UV camera observed.
    pub seen_uv: usize,
    /// Points in the UV view but hidden by a nearer surface.
    pub occluded_uv: usize,
    /// Points above the thermal threshold.
    pub hot: usize,
    /// Points above the UV threshold.
    pub uv_highlight: usize,
    /// Thermal stamp minus RGB-D stamp used, seconds (None without thermal).
    pub thermal_skew_s: Option<f64>,
    /// UV stamp minus RGB-D stamp used, seconds (None without UV).
    pub uv_skew_s: Option<f64>,
    /// Whether the rig's motion during the thermal skew was compensated.
    pub thermal_motion_compensated: bool,
    /// Whether the rig's motion during the UV skew was compensated.
    pub uv_motion_compensated: bool,
    /// The eq. 7 thresholds used.
    pub thresholds: Thresholds,
}

/// Per-row counts summed across threads.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Counts {
    with_depth: usize,
    seen_thermal: usize,
    occluded_thermal: usize,
    mixed_thermal: usize,
    seen_uv: usize,
    occluded_uv: usize,
    hot: usize,
    uv_highlight: usize,
}

impl Counts {
    fn add(a: Counts, b: Counts) -> Counts {
        Counts {
            with_depth: a.with_depth + b.with_depth,
            seen_thermal: a.seen_thermal + b.seen_thermal,
            occluded_thermal: a.occluded_thermal + b.occluded_thermal,
            mixed_thermal: a.mixed_thermal + b.mixed_thermal,
            seen_uv: a.seen_uv + b.seen_uv,
            occluded_uv: a.occluded_uv + b.occluded_uv,
            hot: a.hot + b.hot,
            uv_highlight: a.uv_highlight + b.uv_highlight,
        }
    }
}

/// A thermal or UV camera of the rig with its z-buffer.
#[derive(Debug)]
struct Target {
    /// The camera at its calibrated cam_from_rgb.
    cam_from_rgb: Isometry3<f64>,
    /// The camera used for this frame (motion compensation folded in).
    camera: TargetCamera,
    zbuf: ZBuffer,
    /// Per pixel of the camera, the nearest depth of the bilinear footprint whose top-left it
    /// is (thermal: rows of `width`; UV: of `width + 1`, the padded layout of the codes).
    near: Vec<f32>,
    /// Per pixel, the farthest nearest-depth within the edge radius of the bilinear footprint
    /// whose top-left it is (thermal only).
    far: Vec<f32>,
    /// Scratch row pass of `far`.
    far_rows: Vec<f32>,
    /// Thermal: the footprints as pass B reads them (`texels::thermal_texels`).
    tex: Vec<Texel>,
}

impl Target {
    fn new(rc: &sensors::RigCamera, bands: usize) -> Self {
        let camera = TargetCamera::new(&rc.camera, &rc.cam_from_rgb);
        Target {
            cam_from_rgb: rc.cam_from_rgb,
            camera,
            zbuf: ZBuffer::new(camera.width, camera.height, bands),
            // Sized for the (larger) padded layout of `nearest_in_footprint`: allocated once, here.
            near: vec![f32::INFINITY; camera.stride() * camera.height],
            far: Vec::new(),
            far_rows: Vec::new(),
            tex: Vec::new(),
        }
    }

    /// Folds `rgb_then_from_rgb` (motion during the skew) into the projection; returns whether it did.
    fn set_motion(&mut self, rgb_then_from_rgb: Option<Isometry3<f64>>) -> bool {
        let pose = match rgb_then_from_rgb {
            Some(m) => self.cam_from_rgb * m,
            None => self.cam_from_rgb,
        };
        self.camera.set_pose(&pose);
        rgb_then_from_rgb.is_some()
    }
}

/// Fuses RGB-D, thermal and UV frames of one rig into [`FusedCloud`]s; holds the RGB
/// undistortion LUT, the projections, z-buffers and UV scratch images, reused frame to frame.
#[derive(Debug)]
pub struct Fuser {
    config: FusionConfig,
    width: usize,
    height: usize,
    /// Splat buffers per target camera: one per rayon thread of pass 1 (at most [`MAX_BANDS`]).
    bands: usize,
    /// The RGB undistortion LUT as two planes: x/z and y/z of each pixel's ray.
    ray_x: Vec<f32>,
    ray_y: Vec<f32>,
    /// Pass 1's depth of each RGB pixel, metres (NaN without valid depth), read by the normals.
    depth_m: Vec<f32>,
    thermal: Option<Target>,
    uv: Option<Target>,
    uv_pre: Option<UvPreprocessor>,
    picker: ThresholdPicker,
    /// Pass 1's projection of each RGB pixel into the thermal / UV camera, read by pass 2
    /// instead of projecting again: per RGB row, the planes u (NaN where not valid) and v
    /// (`2 * width` values, `TargetCamera::project_row_uv`). Pass 2 decodes them into the
    /// footprint codes and weights (`align::footprint_row`, a few operations a point,
    /// cheaper than a third plane written and read back from memory) and recomputes the depth z
    /// (`TargetCamera::depth_row`: 2 multiplications and 3 fused multiply-adds).
    proj_th: Vec<f32>,
    proj_uv: Vec<f32>,
    /// Per splat slot of pass 1 (rayon thread): one row of splat indices (used right after they are computed).
    splat_rows: Vec<u32>,
    /// Per splat slot of pass 1 (rayon thread): one row of target-camera depths (used right after they are computed).
    z_rows: Vec<f32>,
    /// Per task of pass 2: one row of thermal and one of UV target-camera depths.
    z_rows_b: Vec<f32>,
    /// Per task of pass 2: one row of footprint weights a and one of b (the camera being
    /// sampled; for the points the row kernels leave to the block path).
    weights_b: Vec<f32>,
    /// Per task of pass 2: one row of footprint codes (as `weights_b`).
    codes_b: Vec<u32>,
    /// Zero-size z-buffers standing in for a camera that is absent from a frame.
    idle_th: ZBuffer,
    idle_uv: ZBuffer,
    /// The instruction set of the row kernels.
    simd: Simd,
}

impl Fuser {
    /// A fuser for `rig` (precomputes the RGB undistortion LUT and allocates every buffer).
    pub fn new(rig: &Rig, config: &FusionConfig) -> Result<Self> {
        config.validate()?;
        let (width, height) = (rig.rgb.camera.width as usize, rig.rgb.camera.height as usize);
        let uv_pre = rig.uv.as_ref().map(|c| UvPreprocessor::new(c.camera.width as usize, c.camera.height as usize, &config.uv));
        let bands = rayon::current_num_threads().clamp(1, MAX_BANDS).min(height.max(1));
        let max_target = [rig.thermal.as_ref(), rig.uv.as_ref()]
            .iter()
            .flatten()
            .map(|c| c.camera.width as usize * c.camera.height as usize)
            .max()
            .unwrap_or(0);
        if let Some(big) = [rig.thermal.as_ref(), rig.uv.as_ref()]
            .into_iter()
            .flatten()
            .find(|c| (c.camera.width as usize + 1) * (c.camera.height as usize + 1) >= MAX_TARGET_PIXELS)
        {
            return Err(FusionError::Config {
                field: "rig".into(),
                reason: format!(
                    "the {}x{} thermal/UV camera has too many pixels: the fuser takes fewer than 2^23",
                    big.camera.width, big.camera.height
                ),
            });
        }
        let lut: UndistortLut = rig.rgb.camera.undistort_lut();
        let fuser = Fuser {
            config: config.clone(),
            width,
            height,
            bands,
            ray_x: lut.normalized.iter().map(|r| r[0]).collect(),
            ray_y: lut.normalized.iter().map(|r| r[1]).collect(),
            depth_m: vec![f32::NAN; width * height],
            thermal: rig.thermal.as_ref().map(|c| Target::new(c, bands)),
            uv: rig.uv.as_ref().map(|c| Target::new(c, bands)),
            uv_pre,
            picker: ThresholdPicker::new(max_target),
            proj_th: vec![f32::NAN; 2 * width * height],
            proj_uv: vec![f32::NAN; 2 * width * height],
            splat_rows: vec![NOT_IN_VIEW; bands * width],
            z_rows: vec![f32::NAN; bands * width],
            z_rows_b: vec![f32::NAN; height.div_ceil(PASS_B_ROWS) * 2 * width],
            weights_b: vec![f32::NAN; height.div_ceil(PASS_B_ROWS) * 2 * width],
            codes_b: vec![NOT_IN_VIEW; height.div_ceil(PASS_B_ROWS) * width],
            idle_th: ZBuffer::new(0, 0, bands),
            idle_uv: ZBuffer::new(0, 0, bands),
            simd: Simd::detect(),
        };
        // The long-lived planes on huge pages, also across their boundaries (`huge_pages`).
        let mut spans = vec![span(&fuser.ray_x), span(&fuser.ray_y), span(&fuser.depth_m), span(&fuser.proj_th), span(&fuser.proj_uv)];
        for t in [fuser.thermal.as_ref(), fuser.uv.as_ref()].into_iter().flatten() {
            spans.extend(t.zbuf.spans());
            spans.push(span(&t.near));
        }
        if let Some(pre) = fuser.uv_pre.as_ref() {
            spans.extend(pre.spans());
        }
        collapse(spans);
        Ok(fuser)
    }

    /// The configuration in use.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// The instruction set the row kernels run on ([`Simd::detect`] unless set).
    pub fn simd(&self) -> Simd {
        self.simd
    }

    /// Runs the row kernels on `simd` where the CPU has it (else on the baseline); returns the
    /// one in use. Both give the same cloud bit for bit: this is for comparisons and tests.
    pub fn set_simd(&mut self, simd: Simd) -> Simd {
        self.simd = simd.effective();
        if let Some(pre) = self.uv_pre.as_mut() {
            pre.set_simd(self.simd);
        }
        self.simd
    }

    /// Fuses one frame into `cloud` (resized to the RGB image if needed, otherwise overwritten in
    /// place). `motion` moves points across the thermal/UV skew when poses are known.
    pub fn fuse(&mut self, input: FuseInput<'_>, motion: Option<&MotionCompensation>, cloud: &mut FusedCloud) -> Result<FusionStats> {
        // One hand-over to the thread pool a frame: the passes' parallel sections are then entered
        // from a worker, which costs less than entering from outside the pool at each of them.
        rayon::scope(|_| self.fuse_on_worker(input, motion, cloud))
    }

    /// [`Self::fuse`]'s body, run on a rayon worker.
    fn fuse_on_worker(&mut self, input: FuseInput<'_>, motion: Option<&MotionCompensation>, cloud: &mut FusedCloud) -> Result<FusionStats> {
        self.check_sizes(&input)?;
        let (w, h) = (self.width, self.height);
        if cloud.len() != w * h || cloud.width as usize != w || cloud.normal.len() != w * h {
            cloud.resize(w as u32, h as u32);
        }
        cloud.stamp = input.rgbd.stamp();
        let rgbd_stamp = input.rgbd.stamp();
        let thermal_in = input.thermal.filter(|_| self.thermal.is_some());
        let uv_in = input.uv.filter(|_| self.uv.is_some());
        cloud.thermal_skew_s = thermal_in.map(|t| t.stamp.secs_since(rgbd_stamp));
        cloud.uv_skew_s = uv_in.map(|u| u.stamp.secs_since(rgbd_stamp));

        // Motion during the skews, folded into each camera's cam_from_rgb.
        let motion = motion.filter(|_| self.config.motion_compensation);
        let th_moved = self.thermal.as_mut().is_some_and(|t| t.set_motion(motion.and_then(|m| m.rgb_at_thermal_from_rgb)));
        let uv_moved = self.uv.as_mut().is_some_and(|t| t.set_motion(motion.and_then(|m| m.rgb_at_uv_from_rgb)));

        let mut thresholds = Thresholds::default();

        // Pass A (eqs. 1-3), in parallel with the UV preprocessing and the thresholds: unproject each valid depth
        // pixel, project it into the thermal and UV cameras, and splat its depth there; one
        // z-buffer per rayon thread, merged afterwards.
        let cfg = &self.config;
        let simd = self.simd;
        let use_th = thermal_in.is_some() && self.thermal.is_some();
        let use_uv = uv_in.is_some() && self.uv.is_some();
        let (th_cam, zb_th) = match self.thermal.as_mut().filter(|_| use_th) {
            Some(t) => {
                t.zbuf.clear();
                (Some(t.camera), &mut t.zbuf)
            }
            None => (None, &mut self.idle_th),
        };
        let (uv_cam, zb_uv) = match self.uv.as_mut().filter(|_| use_uv) {
            Some(t) => {
                t.zbuf.clear();
                (Some(t.camera), &mut t.zbuf)
            }
            None => (None, &mut self.idle_uv),
        };
        let (bands_th, bands_uv) = (zb_th.bands_mut(), zb_uv.bands_mut());
        let uv_pre = self.uv_pre.as_mut().filter(|_| use_uv);
        let (ray_x, ray_y) = (&self.ray_x, &self.ray_y);
        let depth = &input.rgbd.depth.image.data;
        let colour = &input.rgbd.color.image.data;
        let depth_range = valid_depth_bounds(cfg.min_depth_m, cfg.max_depth_m);
        let bands = self.bands;
        let (proj_th, proj_uv, depth_m) = (&mut self.proj_th, &mut self.proj_uv, &mut self.depth_m);
        let (splat_rows, z_rows) = (&mut self.splat_rows, &mut self.z_rows);
        // Eq. 7 thresholds, in parallel with pass A: thermal from the kelvin image, UV from the
        // score of the UV preprocessing.
        let (picker, highlight) = (&mut self.picker, &cfg.highlight);
        let ((thermal_thr, uv_thr), ()) = rayon::join(
            || {
                let thermal = thermal_in.map(|t| picker.thermal(highlight, &t.kelvin.data));
                let uv = match (uv_pre, uv_in) {
                    (Some(pre), Some(u)) => {
                        pre.process(&u.intensity.data);
                        picker.uv(highlight, pre.score())
                    }
                    _ => None,
                };
                (thermal, uv)
            },
            || {
                // Splat buffers and scratch rows per rayon thread (see `SplatSlot`), so that pass A
                // runs in tasks of a few rows that either thread takes as it comes free (beside
                // the UV preprocessing) with only `bands` z-buffers to clear and merge.
                let mut slots = (bands_th.iter_mut(), bands_uv.iter_mut(), splat_rows.chunks_mut(w.max(1)), z_rows.chunks_mut(w.max(1)));
                let slots: [Option<Mutex<SplatSlot<'_>>>; MAX_BANDS] = std::array::from_fn(|_| {
                    let (th, uv, splat, z_row) = (slots.0.next()?, slots.1.next()?, slots.2.next()?, slots.3.next()?);
                    Some(Mutex::new(SplatSlot { thermal: th, uv, splat, z_row }))
                });
                let slots = &slots[..bands];
                let task_px = PASS_A_ROWS * w;
                (
                    cloud.position.par_chunks_mut(task_px),
                    cloud.rgb.par_chunks_mut(task_px),
                    cloud.flags.par_chunks_mut(task_px),
                    depth_m.par_chunks_mut(task_px),
                    proj_th.par_chunks_mut(2 * task_px),
                    proj_uv.par_chunks_mut(2 * task_px),
                )
                    .into_par_iter()
                    .enumerate()
                    .for_each(|(t, (pos, rgb, fl, zv, pth, puv))| {
                        let first = t * task_px;
                        let n = pos.len();
                        // This thread's slot: no other task holds it while this one runs (a task
                        // of pass A waits for nothing), so the lock is uncontended; under a pool
                        // of more threads than slots it is shared and the lock serialises it.
                        let slot = rayon::current_thread_index().unwrap_or(0) % slots.len();
                        let Some(slot) = &slots[slot] else { return };
                        let mut slot = slot.lock().unwrap_or_else(|e| e.into_inner());
                        let SplatSlot { thermal: zth, uv: zuv, splat, z_row } = &mut *slot;
                        let band = PassABand {
                            width: w,
                            depth_range,
                            depth: &depth[first..first + n],
                            colour: &colour[first..first + n],
                            ray_x: &ray_x[first..first + n],
                            ray_y: &ray_y[first..first + n],
                            position: pos,
                            rgb,
                            flags: fl,
                            depth_m: zv,
                            splat,
                            z_row,
                            thermal: th_cam.as_ref().map(|cam| (cam, pth, zth.as_mut_slice())),
                            uv: uv_cam.as_ref().map(|cam| (cam, puv, zuv.as_mut_slice())),
                            simd,
                        };
                        simd::pass_a_band(simd, band);
                    });
            },
        );
        // Between the passes, the thermal camera's filters and texels beside the UV camera's
        // footprint minimum (each small, with parallel sections of a few tasks: side by side
        // the two threads do not wait at each other's ends).
        let edge_radius = self.config.thermal_edge_radius_px;
        let (thermal, uv) = (self.thermal.as_mut().filter(|_| use_th).zip(thermal_in), self.uv.as_mut().filter(|_| use_uv));
        rayon::join(
            || {
                if let Some((t, f)) = thermal {
                    t.zbuf.merge();
                    t.zbuf.nearest_in_footprint(simd, t.camera.width, &mut t.near);
                    if edge_radius > 0 {
                        t.zbuf.farthest_near_footprint(simd, edge_radius, &mut t.far, &mut t.far_rows);
                    }
                    let far = (edge_radius > 0).then_some(t.far.as_slice());
                    texels::thermal_texels(simd, &f.kelvin.data, &t.near, far, (t.camera.width, t.camera.height), &mut t.tex);
                }
            },
            || {
                if let Some(t) = uv {
                    t.zbuf.merged_nearest_in_footprint(simd, t.camera.stride(), &mut t.near);
                }
            },
        );
        if let Some((thermal_k, ambient_k)) = thermal_thr {
            (thresholds.thermal_k, thresholds.ambient_k) = (thermal_k, ambient_k);
        }
        thresholds.uv = uv_thr;

        // Pass B: normals, visibility test, bilinear sampling, eq. 7 flags.
        let cfg = &self.config;
        let th = thermal_in.zip(self.thermal.as_ref()).map(|(_, t)| Band::Texels { texels: &t.tex, edge_test: edge_radius > 0 });
        let uvb = uv_in.zip(self.uv.as_ref()).zip(self.uv_pre.as_ref()).map(|((u, t), pre)| Band::Pairs {
            near: &t.near,
            images: (&u.intensity.data, pre.score()),
            size: (u.intensity.width as usize, u.intensity.height as usize),
        });
        let (step, jump) = (cfg.normal_step_px, cfg.normal_max_jump_rel);
        let tol = (cfg.occlusion_abs_m, cfg.occlusion_rel);
        let thr_t = thresholds.thermal_k.unwrap_or(f32::INFINITY);
        let thr_u = thresholds.uv.unwrap_or(f32::INFINITY);
        let position = &cloud.position;
        let (proj_th, proj_uv) = (&self.proj_th, &self.proj_uv);
        let cam_th = self.thermal.as_ref().map(|t| t.camera);
        let cam_uv = self.uv.as_ref().map(|t| t.camera);
        let (depth_m, ray_x, ray_y) = (&self.depth_m, &self.ray_x, &self.ray_y);
        let rows = PASS_B_ROWS * w;
        let counts = (
            cloud.normal.par_chunks_mut(rows),
            cloud.temperature.par_chunks_mut(rows),
            cloud.uv.par_chunks_mut(rows),
            cloud.uv_score.par_chunks_mut(rows),
            cloud.flags.par_chunks_mut(rows),
            self.z_rows_b.par_chunks_mut(2 * w.max(1)),
            self.weights_b.par_chunks_mut(2 * w.max(1)),
            self.codes_b.par_chunks_mut(w.max(1)),
        )
            .into_par_iter()
            .enumerate()
            .map(|(t, (normal, temperature, uv, uv_score, fl, z_rows, weights, codes))| {
                let job = PassBRows {
                    first_row: t * PASS_B_ROWS,
                    rows: RowsAround { depth_m, ray_x, ray_y, position, width: w, height: h },
                    normal_step: step,
                    normal_jump: jump,
                    tol,
                    thresholds: (thr_t, thr_u),
                    thermal: th.as_ref().zip(cam_th.as_ref()).map(|(band, cam)| (band, cam, proj_th.as_slice())),
                    uv: uvb.as_ref().zip(cam_uv.as_ref()).map(|(band, cam)| (band, cam, proj_uv.as_slice())),
                    z_rows,
                    footprints: (codes, weights),
                    simd,
                    normal,
                    temperature,
                    uv_raw: uv,
                    uv_score,
                    flags: fl,
                };
                simd::pass_b_rows(simd, job)
            })
            .reduce(Counts::default, Counts::add);

        Ok(FusionStats {
            pixels: w * h,
            with_depth: counts.with_depth,
            seen_thermal: counts.seen_thermal,
            occluded_thermal: counts.occluded_thermal,
            mixed_thermal: counts.mixed_thermal,
            seen_uv: counts.seen_uv,
            occluded_uv: counts.occluded_uv,
            hot: counts.hot,
            uv_highlight: counts.uv_highlight,
            thermal_skew_s: cloud.thermal_skew_s,
            uv_skew_s: cloud.uv_skew_s,
            thermal_motion_compensated: th_moved && thermal_in.is_some(),
            uv_motion_compensated: uv_moved && uv_in.is_some(),
            thresholds,
        })
    }

    fn check_sizes(&self, input: &FuseInput<'_>) -> Result<()> {
        let (w, h) = (self.width as u32, self.height as u32);
        let check = |image: &'static str, camera: &'static str, got: (u32, u32), want: (u32, u32)| {
            if got != want {
                return Err(FusionError::SizeMismatch { image, camera, got_w: got.0, got_h: got.1, want_w: want.0, want_h: want.1 });
            }
            Ok(())
        };
        let c = &input.rgbd.color.image;
        let d = &input.rgbd.depth.image;
        check("colour", "rgb", (c.width, c.height), (w, h))?;
        check("depth", "rgb", (d.width, d.height), (w, h))?;
        if c.data.len() != (w * h) as usize || d.data.len() != (w * h) as usize {
            return Err(FusionError::SizeMismatch {
                image: "colour/depth",
                camera: "rgb",
                got_w: c.data.len() as u32,
                got_h: 1,
                want_w: w * h,
                want_h: 1,
            });
        }
        if let (Some(t), Some(target)) = (input.thermal, self.thermal.as_ref()) {
            let want = (target.camera.width as u32, target.camera.height as u32);
            check("thermal", "thermal", (t.kelvin.width, t.kelvin.height), want)?;
            if t.kelvin.data.len() != (want.0 * want.1) as usize {
                return Err(FusionError::SizeMismatch {
                    image: "thermal",
                    camera: "thermal",
                    got_w: t.kelvin.data.len() as u32,
                    got_h: 1,
                    want_w: want.0 * want.1,
                    want_h: 1,
                });
            }
        }
        if let (Some(t), Some(target)) = (input.uv, self.uv.as_ref()) {
            let want = (target.camera.width as u32, target.camera.height as u32);
            check("uv", "uv", (t.intensity.width, t.intensity.height), want)?;
            if t.intensity.data.len() != (want.0 * want.1) as usize {
                return Err(FusionError::SizeMismatch {
                    image: "uv",
                    camera: "uv",
                    got_w: t.intensity.data.len() as u32,
                    got_h: 1,
                    want_w: want.0 * want.1,
                    want_h: 1,
                });
            }
        }
        Ok(())
    }
}

/// The closed range `[lo, hi]` of the depths pass A keeps, metres: `z >= lo && z <= hi` holds
/// exactly where `sensors::DepthFrame::is_valid(z) && z >= min_m && z <= max_m` does, for `min_m >= 0`
/// (`FusionConfig::validate`). `z > 0` is `z >= ` the smallest positive f32, and finiteness
/// (below +inf, not NaN) is `z <= f32::MAX`; NaN fails both compares.
pub(super) fn valid_depth_bounds(min_m: f32, max_m: f32) -> (f32, f32) {
    (min_m.max(f32::from_bits(1)), max_m.min(f32::MAX))
}

/// A target camera's share of one band of pass A: the camera, the band's projection planes
/// (u and v: `2 * width` values per row), and the band's z-buffer.
type BandTarget<'a> = (&'a TargetCamera, &'a mut [f32], &'a mut [f32]);

/// One rayon thread's share of pass 1's scratch: its splat buffer of each target camera and one
/// row each of splat indices and depths. The splat takes the minimum depth per pixel, which does
/// not depend on which buffer a point went to nor in what order, so the merged z-buffer (and the
/// cloud) is the same whatever thread ran which rows.
struct SplatSlot<'a> {
    thermal: &'a mut Vec<f32>,
    uv: &'a mut Vec<f32>,
    splat: &'a mut [u32],
    z_row: &'a mut [f32],
}

/// A few RGB rows as pass A reads and writes it (all slices cover the band's pixels).
pub(super) struct PassABand<'a> {
    width: usize,
    /// Valid depth range, metres, closed: [`valid_depth_bounds`].
    depth_range: (f32, f32),
    /// Raw depth, metres.
    depth: &'a [f32],
    colour: &'a [[u8; 3]],
    ray_x: &'a [f32],
    ray_y: &'a [f32],
    position: &'a mut [[f32; 3]],
    rgb: &'a mut [[u8; 3]],
    flags: &'a mut [u8],
    /// Depth used, metres (NaN without valid depth).
    depth_m: &'a mut [f32],
    /// Scratch: one row of splat indices.
    splat: &'a mut [u32],
    /// Scratch: one row of target-camera depths.
    z_row: &'a mut [f32],
    thermal: Option<BandTarget<'a>>,
    uv: Option<BandTarget<'a>>,
    /// The instruction set of the unprojection ([`simd::unproject_row`]).
    simd: Simd,
}

/// Pass A over a few RGB rows (eqs. 1-3 and the splat); called through [`simd::pass_a_band`].
/// `ROUND`: floors by the rounding instruction (`TargetCamera::project_row_floored`), for the
/// AVX2 kernel; the same results bit for bit.
#[inline(always)]
pub(super) fn pass_a_band<const ROUND: bool>(band: PassABand<'_>) {
    let PassABand { width: w, depth_range, depth, colour, ray_x, ray_y, position, rgb, flags: fl, depth_m, splat, z_row, simd, .. } = band;
    rgb.copy_from_slice(colour);
    // Row by row, so that eqs. 2-3 read the row eq. 1 has just written while it is in L1
    // (a band's depth and rays do not fit in the caches: a second pass read them again from memory).
    let (mut thermal, mut uv) = (band.thermal, band.uv);
    let rows = depth_m.chunks_exact_mut(w).zip(ray_x.chunks_exact(w).zip(ray_y.chunks_exact(w)));
    let rows = rows.zip(position.chunks_exact_mut(w).zip(fl.chunks_exact_mut(w)).zip(depth.chunks_exact(w)));
    for (r, ((z, (rx, ry)), ((pos, fl), raw))) in rows.enumerate() {
        // Eq. 1: unproject each valid depth pixel (NaN otherwise); under AVX2 eight at a time
        // (`simd::unproject_row`), the rest here.
        let done = simd::unproject_row(simd, raw, (rx, ry), depth_range, (&mut *z, &mut *pos, &mut *fl));
        unproject_pixels(&raw[done..], (&rx[done..], &ry[done..]), depth_range, (&mut z[done..], &mut pos[done..], &mut fl[done..]));
        // Eqs. 2-3 and the splat, per camera.
        let z = &*z;
        for target in [thermal.as_mut(), uv.as_mut()].into_iter().flatten() {
            let (cam, proj, zbuf) = target;
            let proj = &mut proj[2 * w * r..2 * w * (r + 1)];
            project_and_splat::<ROUND>(simd, cam, (z, rx, ry), proj, (splat, &mut *z_row), zbuf);
        }
    }
}

/// Eq. 1 for RGB pixels given as raw depth (metres) and rays (x/z, y/z): per pixel the depth
/// used (NaN unless within the closed range `[lo, hi]`, [`valid_depth_bounds`]), the point
/// `[x * z, y * z, z]` (NaN without valid depth) and the flags ([`flags::VALID_DEPTH`] or none).
/// [`simd::unproject_row`] computes the same bits eight pixels at a time.
#[inline(always)]
pub(super) fn unproject_pixels(
    depth: &[f32],
    (ray_x, ray_y): (&[f32], &[f32]),
    (lo, hi): (f32, f32),
    (depth_m, position, fl): (&mut [f32], &mut [[f32; 3]], &mut [u8]),
) {
    let pixels = position.iter_mut().zip(fl.iter_mut()).zip(depth_m.iter_mut()).zip(depth).zip(ray_x.iter().zip(ray_y));
    for ((((p, f), zo), &z), (&x, &y)) in pixels {
        // `sensors::DepthFrame::is_valid(z) && z >= min_depth_m && z <= max_depth_m` as two compares.
        let ok = (z >= lo) & (z <= hi);
        let z = if ok { z } else { f32::NAN };
        *zo = z;
        // NaN where the depth is not valid (as the vector kernel, whatever the ray).
        *p = if ok { [x * z, y * z, z] } else { [f32::NAN; 3] };
        *f = if ok { flags::VALID_DEPTH } else { 0 };
    }
}

/// Eqs. 2-3 for one RGB row given as (depth, ray x/z, ray y/z): projects each point into a
/// target camera, storing the planes u, v in `proj` (`2 * width` values) for pass B, then
/// splats the depths into a splat buffer `zbuf` (`splat`, `pz`: scratch for one row of pixel
/// indices and depths).
#[inline(always)]
fn project_and_splat<const ROUND: bool>(
    simd: Simd,
    camera: &TargetCamera,
    (z, ray_x, ray_y): (&[f32], &[f32], &[f32]),
    proj: &mut [f32],
    (splat, pz): (&mut [u32], &mut [f32]),
    zbuf: &mut [f32],
) {
    let w = z.len();
    let (u, v) = proj.split_at_mut(w);
    // A point out of view goes to the buffer's sink, its last value (`ZBuffer::bands_mut`), beyond
    // every pixel's index: `project_row_uv` writes the sink's index for it, so that the
    // splat itself has no test per point.
    let sink = zbuf.len().checked_sub(1).and_then(|s| u32::try_from(s).ok());
    camera.project_row_uv::<ROUND>((z, ray_x, ray_y), (u, v, &mut *splat, &mut *pz), sink.unwrap_or(NOT_IN_VIEW));
    let Some(sink) = sink else { return };
    let n = splat.len().min(pz.len());
    // A pixel's index is below width * height; a buffer too short for that (not made by
    // `ZBuffer::new` for this camera) has its indices clamped to the sink here.
    if (sink as usize) < camera.width * camera.height {
        for i in splat[..n].iter_mut() {
            *i = (*i).min(sink);
        }
    }
    let (splat, pz) = (&splat[..n], &pz[..n]);
    #[allow(unsafe_code)]
    // SAFETY: every index is at most sink = zbuf.len() - 1 (as below).
    if unsafe { simd::splat_row(simd, zbuf, splat, pz) } {
        return;
    }
    // Four points per step (fewer loop branches); stored unconditionally: a select (one `minss`)
    // instead of a data-dependent branch.
    let splat_one = |zbuf: &mut [f32], i: u32, z: f32| {
        #[allow(unsafe_code)]
        // SAFETY: i <= sink = zbuf.len() - 1: a pixel's index is below width * height <= sink
        // (else clamped just above), and a point outside the image has the sink's index.
        let d = unsafe { zbuf.get_unchecked_mut(i as usize) };
        *d = if z < *d { z } else { *d };
    };
    let (idx4, z4) = (splat.chunks_exact(4), pz.chunks_exact(4));
    let (idx_rest, z_rest) = (idx4.remainder(), z4.remainder());
    for (i, z) in idx4.zip(z4) {
        for k in 0..4 {
            splat_one(zbuf, i[k], z[k]);
        }
    }
    for (&i, &z) in idx_rest.iter().zip(z_rest) {
        splat_one(zbuf, i, z);
    }
}

/// A target camera as pass B reads it: its images and z-buffer, the camera (for the depths and
/// footprints), and pass A's projection planes (u, v) of every RGB pixel.
type RowsTarget<'a> = (&'a Band<'a>, &'a TargetCamera, &'a [f32]);

/// Up to [`PASS_B_ROWS`] RGB rows of pass B: the inputs and the rows of the cloud written.
pub(super) struct PassBRows<'a> {
    /// Index of the first RGB row.
    first_row: usize,
    rows: RowsAround<'a>,
    normal_step: usize,
    normal_jump: f32,
    /// Occlusion tolerance: absolute (metres) and relative to depth.
    tol: (f32, f32),
    /// Eq. 7 thresholds: thermal (kelvin) and UV score.
    thresholds: (f32, f32),
    thermal: Option<RowsTarget<'a>>,
    uv: Option<RowsTarget<'a>>,
    normal: &'a mut [[f32; 3]],
    temperature: &'a mut [f32],
    uv_raw: &'a mut [f32],
    uv_score: &'a mut [f32],
    flags: &'a mut [u8],
    /// Scratch: one row of thermal and one of UV target-camera depths.
    z_rows: &'a mut [f32],
    /// Scratch: one row of footprint codes, and one each of the weights a and b.
    footprints: (&'a mut [u32], &'a mut [f32]),
    /// The instruction set of the row kernels (for pass B's gathers, [`simd::gather_texels`]).
    simd: Simd,
}

/// Pass B over a few rows: normals, visibility test, bilinear sampling, eq. 7 flags; called
/// through [`simd::pass_b_rows`].
#[inline(always)]
pub(super) fn pass_b_rows(job: PassBRows<'_>) -> Counts {
    let PassBRows {
        first_row,
        rows: around,
        normal_step: step,
        normal_jump: jump,
        tol,
        thresholds: (thr_t, thr_u),
        z_rows,
        footprints,
        simd,
        ..
    } = job;
    let w = around.width;
    let (z_th, z_uv) = z_rows.split_at_mut(w);
    let (codes, (qa, qb)) = (&mut footprints.0[..w], footprints.1.split_at_mut(w));
    let mut c = Counts::default();
    // The block path's stack planes, made (and zeroed) only if a row needs them (on the
    // baseline, or for a row's tail under AVX2).
    let mut scratch: Option<Scratch> = None;
    let rows = (
        job.normal.chunks_exact_mut(w),
        job.temperature.chunks_exact_mut(w),
        job.uv_raw.chunks_exact_mut(w),
        job.uv_score.chunks_exact_mut(w),
        job.flags.chunks_exact_mut(w),
    );
    for (k, ((((nrm, temp), uvr), uvs_out), fl)) in rows.0.zip(rows.1).zip(rows.2).zip(rows.3).zip(rows.4).enumerate() {
        let v = first_row + k;
        let range = 2 * w * v..2 * w * (v + 1);
        let (depth_row, rx, ry) =
            (&around.depth_m[w * v..w * (v + 1)], &around.ray_x[w * v..w * (v + 1)], &around.ray_y[w * v..w * (v + 1)]);
        // Summed in u8 lanes over chunks of 255 (32 lanes per AVX2 register; a usize count took
        // 64-bit lanes, 4 per register).
        c.with_depth += fl.chunks(255).map(|f| f.iter().fold(0u8, |n, &f| n + (f & flags::VALID_DEPTH != 0) as u8) as usize).sum::<usize>();
        normals_row(&around, v, (step, jump), simd, nrm, fl);
        // Pixels without valid depth have a NaN projection: never in view.
        match job.thermal {
            Some((band, cam, proj_th)) => {
                let q = Footprints {
                    at: (proj_th[range.clone()].split_at(w), cam.footprint_constants()),
                    code: &mut *codes,
                    a: &mut *qa,
                    b: &mut *qb,
                };
                let qz = DepthRow { camera: cam, points: (depth_row, rx, ry), z: &mut *z_th };
                let out = SampleOut { value: temp, score: None, flags: fl, seen_flag: flags::SEEN_THERMAL, high_flag: flags::HOT };
                let n = sample_row(band, (q, qz), tol, thr_t, out, (simd, &mut scratch));
                c.seen_thermal += n.seen;
                c.occluded_thermal += n.occluded;
                c.mixed_thermal += n.mixed;
                c.hot += n.high;
            }
            None => temp.fill(f32::NAN),
        }
        match job.uv {
            Some((band, cam, proj_uv)) => {
                let q =
                    Footprints { at: (proj_uv[range].split_at(w), cam.footprint_constants()), code: &mut *codes, a: &mut *qa, b: &mut *qb };
                let qz = DepthRow { camera: cam, points: (depth_row, rx, ry), z: &mut *z_uv };
                let out =
                    SampleOut { value: uvr, score: Some(uvs_out), flags: fl, seen_flag: flags::SEEN_UV, high_flag: flags::UV_HIGHLIGHT };
                let n = sample_row(band, (q, qz), tol, thr_u, out, (simd, &mut scratch));
                c.seen_uv += n.seen;
                c.occluded_uv += n.occluded + n.mixed;
                c.uv_highlight += n.high;
            }
            None => {
                uvr.fill(f32::NAN);
                uvs_out.fill(f32::NAN);
            }
        }
    }
    c
}

/// One RGB row's footprints in a target camera: pass A's positions and the camera's constants
/// (the row kernels decode them in registers), and scratch rows into which the rest of the row
/// is decoded for the block path (`align::footprint_row`).
pub(super) struct Footprints<'a> {
    at: simd::Positions<'a>,
    code: &'a mut [u32],
    a: &'a mut [f32],
    b: &'a mut [f32],
}

impl Footprints<'_> {
    /// The points a row has (those with a position and room in the scratch rows).
    fn len(&self) -> usize {
        let ((u, v), _) = self.at;
        u.len().min(v.len()).min(self.code.len()).min(self.a.len()).min(self.b.len())
    }

    /// The codes and weights of the points from `start` (to [`Self::len`]), decoded.
    fn decoded_from(&mut self, start: usize) -> (&[u32], &[f32], &[f32]) {
        let (((u, v), camera), n) = (self.at, self.len());
        let start = start.min(n);
        let (code, a, b) = (&mut self.code[start..n], &mut self.a[start..n], &mut self.b[start..n]);
        footprint_row(camera, (&u[start..n], &v[start..n]), (&mut *code, &mut *a, &mut *b));
        (code, a, b)
    }
}

/// A target camera's images as pass B reads them (see [`texels`]), indexed by the footprint
/// codes of pass A.
pub(super) enum Band<'a> {
    /// The thermal camera: one [`Texel`] per footprint (visibility inputs and the four kelvin
    /// pixels); `edge_test`: whether the texels' far depths are used (the mixed-pixel test).
    Texels { texels: &'a [Texel], edge_test: bool },
    /// The UV camera: the nearest depth of each footprint (rows of width + 1, indexed by the
    /// codes), the intensity and score images read in place, and their (width, height).
    Pairs { near: &'a [f32], images: (&'a [f32], &'a [f32]), size: (usize, usize) },
}

/// Points per block of [`sample_row`]'s two phases (scratch on the stack: about 6 KB, within L1).
/// Each block pays about 400 instructions of set-up (bounds and alias checks of the vector
/// loop); a 640-pixel row takes 4 blocks of 160 instead of 10 of 64.
pub(super) const SAMPLE_BLOCK: usize = 160;

/// One target camera's outputs for one RGB row: the sampled value and (UV) score, NaN where the
/// camera did not observe the point, and the flags to set.
struct SampleOut<'a> {
    value: &'a mut [f32],
    /// The score samples (the threshold then applies to them instead of the values).
    score: Option<&'a mut [f32]>,
    flags: &'a mut [u8],
    /// Flag of an observed point.
    seen_flag: u8,
    /// Flag of an observed point above the threshold.
    high_flag: u8,
}

/// [`sample_row`]'s scratch for one block of points: whether each point is in view, what its
/// footprint reads as one plane per value (the 8 values of the thermal [`Texel`], or the UV
/// footprint's pixel pairs `[d00, s00, d01, s01, d10, s10, d11, s11]`: [`simd::gather_texels`],
/// [`simd::gather_pairs`]), and the UV footprint's nearest depth.
struct Scratch {
    in_view: [bool; SAMPLE_BLOCK],
    planes: [[f32; SAMPLE_BLOCK]; simd::ROW_LANES],
    near: [f32; SAMPLE_BLOCK],
}

impl Scratch {
    fn new() -> Self {
        Scratch { in_view: [false; SAMPLE_BLOCK], planes: [[0.0; SAMPLE_BLOCK]; simd::ROW_LANES], near: [0.0; SAMPLE_BLOCK] }
    }
}

/// What [`sample_row`] counted.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RowSamples {
    /// Observed points (in view, visible, unmixed, finite reading).
    pub(super) seen: usize,
    /// In view but hidden by a nearer surface.
    pub(super) occluded: usize,
    /// Visible, but at a depth edge (the reading mixes a farther surface in).
    pub(super) mixed: usize,
    /// Observed and above the threshold.
    pub(super) high: usize,
}

/// The target-camera depths of one RGB row, computed where they are used: the camera, the row's
/// depths and rays (as [`TargetCamera::depth_row`] reads them) and scratch for the depths the
/// block path reads (the AVX2 kernels compute them in registers).
pub(super) struct DepthRow<'a> {
    camera: &'a TargetCamera,
    points: (&'a [f32], &'a [f32], &'a [f32]),
    z: &'a mut [f32],
}

impl DepthRow<'_> {
    /// The depths of the points `from..` of the row, into the scratch and returned.
    fn depths_from(&mut self, from: usize) -> &[f32] {
        let (d, x, y) = self.points;
        let n = self.z.len().min(d.len());
        let from = from.min(n);
        self.camera.depth_row(&d[from..n], &x[from..], &y[from..], &mut self.z[from..n]);
        &self.z[..n]
    }

    /// What [`simd::texel_samples`] and [`simd::pair_samples`] read: the row's depths and rays
    /// and the camera's depth coefficients.
    fn parts(&self) -> simd::RowDepth<'_> {
        (self.points, self.camera.depth_coefficients())
    }
}

/// One RGB row's samples of a target camera at pass A's projections (footprint codes, weights
/// a, b and depths z): hidden when a point nearer by more than `tol.0 + tol.1 * z` metres was
/// splatted into any of the four pixels read, mixed when one of them sees only a surface
/// farther by as much within the edge radius, else the bilinear samples of the image (and of
/// the score), observed where finite. Per block of points, a load phase copies each footprint's
/// texel (thermal) or pixel pairs (UV) into stack planes and a branch-free phase (vectorised)
/// tests and interpolates them.
#[inline(always)]
fn sample_row(
    band: &Band<'_>,
    (q, qz): (Footprints<'_>, DepthRow<'_>),
    tol: (f32, f32),
    thr: f32,
    out: SampleOut<'_>,
    (simd, scratch): (Simd, &mut Option<Scratch>),
) -> RowSamples {
    let SampleOut { value, score, flags: fl, seen_flag, high_flag } = out;
    let flag_bits = (seen_flag, high_flag);
    match *band {
        Band::Texels { texels, edge_test } => {
            if let Some(score) = score {
                score.fill(f32::NAN);
            }
            if edge_test {
                sample_texels::<true>(texels, (q, qz), tol, thr, (value, fl, flag_bits), (simd, scratch))
            } else {
                sample_texels::<false>(texels, (q, qz), tol, thr, (value, fl, flag_bits), (simd, scratch))
            }
        }
        Band::Pairs { near, images, size } => {
            sample_pairs((near, images, size), (q, qz), tol, thr, (value, score, fl, flag_bits), (simd, scratch))
        }
    }
}

/// [`sample_row`] on thermal texels, with the edge test when `FAR`.
#[inline(always)]
fn sample_texels<const FAR: bool>(
    texels: &[Texel],
    (mut q, mut qz): (Footprints<'_>, DepthRow<'_>),
    tol: (f32, f32),
    thr: f32,
    (value, fl, (seen_flag, high_flag)): (&mut [f32], &mut [u8], (u8, u8)),
    (simd, scratch): (Simd, &mut Option<Scratch>),
) -> RowSamples {
    let n = q.len().min(qz.z.len()).min(value.len()).min(fl.len());
    let mut counts = RowSamples::default();
    if texels.is_empty() {
        value.fill(f32::NAN);
        return counts;
    }
    const B: usize = SAMPLE_BLOCK;
    // Under AVX2 the whole row eight points at a time, the texels transposed and tested in
    // registers (`simd::texel_samples`); the rest in blocks through the stack planes.
    let step = SampleStep { tol, thr, seen_flag, high_flag, edge_test: FAR };
    let (points, depth) = qz.parts();
    let ((u, v), camera) = q.at;
    let (mut start, c) =
        simd::texel_samples(simd, texels, ((&u[..n], &v[..n]), camera), (points, depth), (&mut value[..n], &mut fl[..n]), step);
    counts.seen += c.seen;
    counts.occluded += c.occluded;
    counts.mixed += c.mixed;
    counts.high += c.high;
    if start >= n {
        return counts;
    }
    let Scratch { in_view, planes, .. } = scratch.get_or_insert_with(Scratch::new);
    let (from, qz) = (start, qz.depths_from(start));
    let (code, qa, qb) = q.decoded_from(from);
    while start < n {
        let len = (n - start).min(B);
        let (i, j) = (start - from, start - from + len);
        let (code, qa, qb, qz) = (&code[i..j], &qa[i..j], &qb[i..j], &qz[start..start + len]);
        // Phase 1: one texel per point as one plane per value (the last texel for a point not
        // in view, masked below; NOT_IN_VIEW is beyond every texel).
        simd::gather_texels(simd, texels, code, in_view, planes);
        // Phase 2: the tests and the bilinear arithmetic of `Footprint::sample`, branch-free.
        let (value, fl) = (&mut value[start..start + len], &mut fl[start..start + len]);
        let step = SampleStep { tol, thr, seen_flag, high_flag, edge_test: FAR };
        let c = simd::texel_block(simd, planes, in_view, (qz, qa, qb), value, fl, step);
        counts.seen += c.seen;
        counts.occluded += c.occluded;
        counts.mixed += c.mixed;
        counts.high += c.high;
        start += len;
    }
    counts
}

/// The per-block constants of [`texel_block`] and [`pair_block`]: the occlusion tolerance
/// (absolute metres, relative to depth), the eq. 7 threshold, the flags to set, and whether the
/// thermal edge test is on.
#[derive(Debug, Clone, Copy)]
pub(super) struct SampleStep {
    pub(super) tol: (f32, f32),
    pub(super) thr: f32,
    pub(super) seen_flag: u8,
    pub(super) high_flag: u8,
    pub(super) edge_test: bool,
}

/// The branch-free phase of [`sample_texels`] on one block (the first `value.len()` points of
/// the planes of [`simd::gather_texels`]): visibility and edge tests, bilinear sample, flags,
/// counts. Called through [`simd::texel_block`], whose function arguments tell the compiler
/// that the outputs alias none of the inputs (inlined into pass B it checked that at run time
/// for every block).
#[inline(always)]
pub(super) fn texel_block(
    planes: &[[f32; SAMPLE_BLOCK]; simd::ROW_LANES],
    in_view: &[bool; SAMPLE_BLOCK],
    (qz, qa, qb): (&[f32], &[f32], &[f32]),
    value: &mut [f32],
    fl: &mut [u8],
    step: SampleStep,
) -> RowSamples {
    let SampleStep { tol, thr, seen_flag, high_flag, edge_test } = step;
    let len = value.len().min(fl.len()).min(qz.len()).min(qa.len()).min(qb.len()).min(SAMPLE_BLOCK);
    let [p_near, p_far, p_d00, _, p_d10, _, p_top, p_bottom] = planes;
    let (mut seen_n, mut occluded_n, mut mixed_n, mut high_n) = (0u32, 0u32, 0u32, 0u32);
    for k in 0..len {
        let (z, a, b) = (qz[k], qa[k], qb[k]);
        let (near, far, d00, d10, d_top, d_bottom) = (p_near[k], p_far[k], p_d00[k], p_d10[k], p_top[k], p_bottom[k]);
        let in_view = in_view[k];
        let margin = tol.0 + tol.1 * z;
        let visible = z <= near + margin;
        let mixed = edge_test & (far > z + margin);
        let top = d00 + a * d_top;
        let bottom = d10 + a * d_bottom;
        let x = top + b * (bottom - top);
        // 0/1 in 32-bit lanes, as in `pair_block`.
        let (in_view, visible, mixed) = (in_view as u32, visible as u32, mixed as u32);
        let seen = in_view & visible & (mixed ^ 1) & x.is_finite() as u32;
        value[k] = if seen != 0 { x } else { f32::NAN };
        let high = seen & (x > thr) as u32;
        fl[k] |= ((seen * seen_flag as u32) | (high * high_flag as u32)) as u8;
        seen_n += seen;
        occluded_n += in_view & (visible ^ 1);
        mixed_n += in_view & visible & mixed;
        high_n += high;
    }
    RowSamples { seen: seen_n as usize, occluded: occluded_n as usize, mixed: mixed_n as usize, high: high_n as usize }
}

/// The branch-free phase of [`sample_pairs`] on one block (the planes and nearest depths of
/// [`simd::gather_pairs`]): visibility test, bilinear samples of the image and the score,
/// flags (the threshold on the score), counts. Called through [`simd::pair_block`] (see
/// [`texel_block`]).
#[inline(always)]
pub(super) fn pair_block(
    (planes, near): (&[[f32; SAMPLE_BLOCK]; simd::ROW_LANES], &[f32; SAMPLE_BLOCK]),
    in_view: &[bool; SAMPLE_BLOCK],
    (qz, qa, qb): (&[f32], &[f32], &[f32]),
    value: &mut [f32],
    score: &mut [f32],
    fl: &mut [u8],
    step: SampleStep,
) -> RowSamples {
    let SampleStep { tol, thr, seen_flag, high_flag, .. } = step;
    let len = value.len().min(score.len()).min(fl.len()).min(qz.len()).min(qa.len()).min(qb.len()).min(SAMPLE_BLOCK);
    let (mut seen_n, mut occluded_n, mut high_n) = (0u32, 0u32, 0u32);
    for k in 0..len {
        let (z, a, b) = (qz[k], qa[k], qb[k]);
        let (d00, s00, d01, s01) = (planes[0][k], planes[1][k], planes[2][k], planes[3][k]);
        let (d10, s10, d11, s11) = (planes[4][k], planes[5][k], planes[6][k], planes[7][k]);
        let in_view = in_view[k];
        let margin = tol.0 + tol.1 * z;
        let visible = z <= near[k] + margin;
        let bilinear = |p00: f32, p01: f32, p10: f32, p11: f32| {
            let top = p00 + a * (p01 - p00);
            let bottom = p10 + a * (p11 - p10);
            top + b * (bottom - top)
        };
        let x = bilinear(d00, d01, d10, d11);
        let sx = bilinear(s00, s01, s10, s11);
        // The tests as 0/1 in 32-bit lanes, the width of the float compares (as bools the
        // vectoriser packed and widened each mask between 32-, 16- and 8-bit lanes).
        let (in_view, visible) = (in_view as u32, visible as u32);
        let seen = in_view & visible & x.is_finite() as u32;
        value[k] = if seen != 0 { x } else { f32::NAN };
        score[k] = if seen != 0 { sx } else { f32::NAN };
        let high = seen & (sx > thr) as u32;
        fl[k] |= ((seen * seen_flag as u32) | (high * high_flag as u32)) as u8;
        seen_n += seen;
        occluded_n += in_view & (visible ^ 1);
        high_n += high;
    }
    RowSamples { seen: seen_n as usize, occluded: occluded_n as usize, mixed: 0, high: high_n as usize }
}

/// The outputs of [`sample_pairs`]: values, scores (None: nothing is observed), flags, and the
/// seen and high flag bits.
type PairOut<'a> = (&'a mut [f32], Option<&'a mut [f32]>, &'a mut [u8], (u8, u8));

/// [`sample_row`] on UV pixel pairs: the threshold applies to the score.
#[inline(always)]
fn sample_pairs(
    images: simd::UvImages<'_>,
    (mut q, mut qz): (Footprints<'_>, DepthRow<'_>),
    tol: (f32, f32),
    thr: f32,
    (value, score, fl, (seen_flag, high_flag)): PairOut<'_>,
    (simd, scratch): (Simd, &mut Option<Scratch>),
) -> RowSamples {
    let mut counts = RowSamples::default();
    let Some(score) = score else {
        value.fill(f32::NAN);
        return counts;
    };
    let n = q.len().min(qz.z.len()).min(value.len()).min(fl.len()).min(score.len());
    // A code c is in view below `limit` (NOT_IN_VIEW is beyond it).
    let (near_img, (data, score_img), (w, h)) = images;
    let limit = near_img.len();
    if limit == 0 || w == 0 || h == 0 || data.len() < w * h || score_img.len() < w * h {
        value.fill(f32::NAN);
        score.fill(f32::NAN);
        return counts;
    }
    const B: usize = SAMPLE_BLOCK;
    // Under AVX2 the whole row eight points at a time in registers (`simd::pair_samples`), the
    // rest in blocks through the stack planes.
    let step = SampleStep { tol, thr, seen_flag, high_flag, edge_test: false };
    let (points, depth) = qz.parts();
    let ((u, v), camera) = q.at;
    let (mut start, c) = simd::pair_samples(
        simd,
        images,
        ((&u[..n], &v[..n]), camera),
        (points, depth),
        (&mut value[..n], &mut score[..n], &mut fl[..n]),
        step,
    );
    counts.seen += c.seen;
    counts.occluded += c.occluded;
    counts.high += c.high;
    if start >= n {
        return counts;
    }
    let Scratch { in_view, planes, near } = scratch.get_or_insert_with(Scratch::new);
    let (from, qz) = (start, qz.depths_from(start));
    let (code, qa, qb) = q.decoded_from(from);
    while start < n {
        let len = (n - start).min(B);
        let (i, j) = (start - from, start - from + len);
        let (code, qa, qb, qz) = (&code[i..j], &qa[i..j], &qb[i..j], &qz[start..start + len]);
        // Phase 1: per point the footprint's nearest depth and its pixels of both images.
        simd::gather_pairs(images, code, (in_view, near), planes);
        // Phase 2: the tests and the bilinear arithmetic of `Footprint::sample`, branch-free.
        let (value, score, fl) = (&mut value[start..start + len], &mut score[start..start + len], &mut fl[start..start + len]);
        let step = SampleStep { tol, thr, seen_flag, high_flag, edge_test: false };
        let c = simd::pair_block(simd, (planes, near), in_view, (qz, qa, qb), value, score, fl, step);
        counts.seen += c.seen;
        counts.occluded += c.occluded;
        counts.high += c.high;
        start += len;
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random f32 in [0, 1) (xorshift).
    fn rnd(s: &mut u64) -> f32 {
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        (*s >> 40) as f32 / (1u64 << 24) as f32
    }

    #[test]
    fn the_row_sample_kernels_give_the_block_path_bits() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let n = 203; // 25 groups of 8 and a tail of 3
        let (texels_n, (w, h)) = (300usize, (20usize, 18usize));
        let texels: Vec<Texel> = (0..texels_n)
            .map(|k| {
                let t: [f32; 4] = std::array::from_fn(|_| 290.0 + 20.0 * rnd(&mut seed));
                let t = if k % 17 == 0 { [f32::NAN, t[1], t[2], t[3]] } else { t };
                [1.0 + rnd(&mut seed), 1.0 + rnd(&mut seed), t[0], t[1], t[2], t[3], t[1] - t[0], t[3] - t[2]]
            })
            .collect();
        let (image, score_img): (Vec<f32>, Vec<f32>) =
            (0..w * h).map(|k| (if k % 23 == 0 { f32::NAN } else { 10.0 * rnd(&mut seed) }, 4.0 * rnd(&mut seed) - 1.0)).unzip();
        let near: Vec<f32> = (0..(w + 1) * h).map(|_| 1.0 + rnd(&mut seed)).collect();
        // Positions in a 20 x 18 camera (codes v0 * 21 + u0 up to 375, some beyond the texels):
        // NaN (not valid), outside the pixel centres, on the last column and row, inside.
        let camera_at = (20.0f32, 19.0f32, 17.0f32);
        let (u, v): (Vec<f32>, Vec<f32>) = (0..n)
            .map(|k| {
                let (u, v) = ((rnd(&mut seed) * 19.0).floor() + rnd(&mut seed), (rnd(&mut seed) * 17.0).floor() + rnd(&mut seed));
                match k {
                    _ if k % 11 == 0 => (f32::NAN, v),
                    _ if k % 13 == 0 => (u, -0.25),
                    _ if k % 19 == 0 => (19.5, v),
                    _ if k % 29 == 0 => (19.0, v),
                    _ if k % 31 == 0 => (u, 17.0),
                    _ => (u, v),
                }
            })
            .unzip();
        let (mut code, mut qa, mut qb) = (vec![0u32; n], vec![0.0f32; n], vec![0.0f32; n]);
        macro_rules! q {
            () => {
                Footprints { at: ((&u, &v), camera_at), code: &mut code, a: &mut qa, b: &mut qb }
            };
        }
        // Points at depths 1-2 m seen by a camera slightly moved and turned from the RGB one.
        let depth: Vec<f32> = (0..n).map(|_| 1.0 + rnd(&mut seed)).collect();
        let (rx, ry): (Vec<f32>, Vec<f32>) = (0..n).map(|_| (0.6 * rnd(&mut seed) - 0.3, 0.4 * rnd(&mut seed) - 0.2)).unzip();
        let pose = nalgebra::Isometry3::new(nalgebra::Vector3::new(0.04, -0.01, 0.02), nalgebra::Vector3::new(0.01, -0.03, 0.005));
        let camera = TargetCamera::new(&sensors::PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1), &pose);
        let mut z_row = vec![f32::NAN; n];
        macro_rules! qz {
            () => {
                DepthRow { camera: &camera, points: (&depth, &rx, &ry), z: &mut z_row }
            };
        }
        let (tol, thr) = ((0.02, 0.01), 300.0);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Value and score bits, flags, counts of the first simd, per far-depth setting.
        type Row = (Vec<u32>, Vec<u32>, Vec<u8>, [usize; 4]);
        let mut want: [Option<Row>; 2] = [None, None];
        for simd in [Simd::Baseline, Simd::Avx2] {
            for far in [false, true] {
                let (mut value, mut fl, mut scratch) = (vec![0.0f32; n], vec![0x40u8; n], None);
                let c = if far {
                    sample_texels::<true>(&texels, (q!(), qz!()), tol, thr, (&mut value, &mut fl, (1, 2)), (simd, &mut scratch))
                } else {
                    sample_texels::<false>(&texels, (q!(), qz!()), tol, thr, (&mut value, &mut fl, (1, 2)), (simd, &mut scratch))
                };
                let (mut uv, mut score, mut ufl) = (vec![0.0f32; n], vec![0.0f32; n], vec![0x40u8; n]);
                let u = sample_pairs(
                    (&near, (&image, &score_img), (w, h)),
                    (q!(), qz!()),
                    tol,
                    0.5,
                    (&mut uv, Some(&mut score), &mut ufl, (4, 8)),
                    (simd, &mut scratch),
                );
                let mut fl_all = fl.clone();
                fl_all.extend(&ufl);
                let got = (
                    [bits(&value), bits(&uv)].concat(),
                    bits(&score),
                    fl_all,
                    [c.seen + 1000 * u.seen, c.occluded + 1000 * u.occluded, c.mixed, c.high + 1000 * u.high],
                );
                assert!(c.seen > 10 && c.occluded > 10 && u.seen > 10 && u.occluded > 10, "{simd:?}: the row exercises the tests");
                if far {
                    assert!(c.mixed > 0);
                }
                match &want[far as usize] {
                    Some(w) => assert_eq!(w, &got, "{simd:?}, far depths {far}"),
                    None => want[far as usize] = Some(got),
                }
            }
        }
    }

    /// The UV kernel's window path (every footprint of a group within 8 pixels of the first
    /// lane's, as along an RGB row) against the block path, with groups that take it (a sweep at
    /// ~1 pixel a point, one crossing from the end of a row to the next) and groups that must
    /// not (a span of 8 or more pixels, a lane out of view, a lane on the last column, a window
    /// that would read past the image's last pixel).
    #[test]
    fn the_uv_window_path_gives_the_block_path_bits() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let (w, h) = (20usize, 18usize);
        let (image, score_img): (Vec<f32>, Vec<f32>) =
            (0..w * h).map(|k| (if k % 37 == 0 { f32::NAN } else { 10.0 * rnd(&mut seed) }, 4.0 * rnd(&mut seed) - 1.0)).unzip();
        let near: Vec<f32> = (0..(w + 1) * h).map(|_| 1.0 + 0.6 * rnd(&mut seed)).collect();
        let camera_at = (20.0f32, 19.0f32, 17.0f32);
        // Per group of 8: the first position and the step along u (v drifts by 0.02 a point).
        let groups: [((f32, f32), f32); 11] = [
            ((0.3, 2.4), 0.97),
            ((5.1, 7.9), 1.0),
            ((2.0, 0.0), 0.5),
            ((0.0, 3.5), 1.3),   // 9.1 pixels: no window
            ((11.2, 16.5), 0.9), // the last two rows, read up to the image's last pixel
            ((12.1, 16.2), 0.8), // a window would read past the last pixel: no window
            ((10.6, 15.2), 1.02),
            ((12.4, 9.3), 1.05), // past the last column: a lane out of view
            ((3.7, 12.0), 0.0),  // one footprint, 8 times
            ((11.0, 4.1), 1.0),  // the last lane on the last column
            ((1.0, 6.6), 0.8),
        ];
        let (mut u, mut v): (Vec<f32>, Vec<f32>) =
            groups.iter().flat_map(|&((u0, v0), du)| (0..8).map(move |k| (u0 + du * k as f32, v0 + 0.02 * k as f32))).unzip();
        // A group crossing from the end of row 5 to the start of row 6 (top-left indices 116 to
        // 122, codes 121 to 128).
        u.extend([16.2, 17.5, 18.1, 18.9, 0.4, 1.2, 2.1, 2.7]);
        v.extend([5.3, 5.4, 5.2, 5.6, 6.1, 6.3, 6.2, 6.5]);
        let n = u.len();
        let (mut code, mut qa, mut qb) = (vec![0u32; n], vec![0.0f32; n], vec![0.0f32; n]);
        let depth: Vec<f32> = (0..n).map(|_| 1.0 + rnd(&mut seed)).collect();
        let (rx, ry): (Vec<f32>, Vec<f32>) = (0..n).map(|_| (0.6 * rnd(&mut seed) - 0.3, 0.4 * rnd(&mut seed) - 0.2)).unzip();
        let pose = nalgebra::Isometry3::new(nalgebra::Vector3::new(-0.05, -0.015, 0.0), nalgebra::Vector3::new(-0.008, 0.012, 0.003));
        let camera = TargetCamera::new(&sensors::PinholeCamera::ideal(20, 18, 19.0, 19.0, 10.0, 9.0), &pose);
        let mut z_row = vec![f32::NAN; n];
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut want = None;
        for simd in [Simd::Baseline, Simd::Avx2] {
            let (mut uv, mut score, mut fl, mut scratch) = (vec![0.0f32; n], vec![0.0f32; n], vec![0x40u8; n], None);
            let c = sample_pairs(
                (&near, (&image, &score_img), (w, h)),
                (
                    Footprints { at: ((&u, &v), camera_at), code: &mut code, a: &mut qa, b: &mut qb },
                    DepthRow { camera: &camera, points: (&depth, &rx, &ry), z: &mut z_row },
                ),
                (0.02, 0.01),
                0.5,
                (&mut uv, Some(&mut score), &mut fl, (4, 8)),
                (simd, &mut scratch),
            );
            assert!(c.seen > 20 && c.occluded > 5 && c.high > 5, "{simd:?}: the groups exercise the tests: {c:?}");
            let got = (bits(&uv), bits(&score), fl, [c.seen, c.occluded, c.high]);
            match &want {
                Some(w) => assert_eq!(w, &got, "{simd:?}"),
                None => want = Some(got),
            }
        }
    }

    #[test]
    fn the_depth_bounds_keep_exactly_the_valid_depths_in_range() {
        let tiny = f32::from_bits(1);
        let zs = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -1.0,
            -0.0,
            0.0,
            tiny,
            1e-30,
            0.0999999,
            0.1,
            0.5,
            10.0,
            10.000001,
            f32::MAX,
        ];
        for (min_m, max_m) in [(0.1f32, 10.0f32), (0.0, 10.0), (0.0, f32::INFINITY), (0.1, f32::INFINITY), (0.0, f32::MAX), (tiny, 1e-30)] {
            let (lo, hi) = valid_depth_bounds(min_m, max_m);
            for z in zs {
                let want = sensors::DepthFrame::is_valid(z) && z >= min_m && z <= max_m;
                assert_eq!((z >= lo) & (z <= hi), want, "z = {z:e}, range [{min_m:e}, {max_m:e}]");
            }
        }
    }
}
