//! Gauss-Newton on SE(3) (KISS-ICP's `AlignPointsToMap`, with several residuals and a prior):
//! each iteration moves the frame points by the current `world_from_rgb`, takes the nearest map
//! point within the correspondence threshold, stacks the robustly weighted residuals, adds the
//! constant-velocity prior, solves the 6x6 normal equations and applies the update on the left.

use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};
use rayon::prelude::*;

use super::direct::DirectTerm;
use super::kernel::RobustKernel;
use super::local_map::LocalMap;
use super::neighbourhood::Neighbourhood;
use super::normal_equations::{add_weighted, to_vector, SymMatrix6};
use super::preprocess::FramePoint;
use super::residuals::Residual;

/// Points per parallel work item.
const CHUNK: usize = 256;

/// The constant-velocity prior: the predicted pose and the information of a deviation from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPrior {
    /// Predicted `world_from_rgb`.
    pub predicted: Isometry3<f64>,
    /// Information (inverse variance) of translation (1/m²) and rotation (1/rad²) deviations.
    pub information: Vector6<f64>,
}

/// What one Gauss-Newton run found.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Estimated `world_from_rgb`.
    pub world_from_rgb: Isometry3<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Points that had a correspondence within the threshold at the last iteration.
    pub correspondences: usize,
    /// Points registered.
    pub points: usize,
    /// Sum of squared point-to-plane residuals of the correspondences, m².
    pub geometric_sse: f64,
    /// Hessian of the point-to-plane term alone (translation, rotation).
    pub hessian_geometric: Matrix6<f64>,
    /// Hessian of all terms, prior excluded.
    pub hessian: Matrix6<f64>,
}

/// Gauss-Newton over a local map with a set of residual terms.
pub struct GaussNewton<'a> {
    /// The map registered against.
    pub map: &'a LocalMap,
    /// Residual terms (point-to-plane first, then photometric, thermal).
    pub residuals: &'a [&'a dyn Residual],
    /// The motion prior, if any.
    pub prior: Option<MotionPrior>,
    /// Stop when the update norm is below this (metres + radians).
    pub min_update: f64,
    /// The direct photometric term against the previous image, with its pyramid level.
    pub direct: Option<(&'a DirectTerm<'a>, usize)>,
}

/// One chunk's sums: lower triangles of the Hessians (all terms; point-to-plane alone), the
/// gradient, the correspondence count and the point-to-plane SSE.
#[derive(Clone, Default)]
struct Accum {
    h: SymMatrix6,
    b: [f64; 6],
    hg: SymMatrix6,
    n: usize,
    sse: f64,
}

impl Accum {
    fn merge(mut self, o: Accum) -> Accum {
        self.h.add(&o.h);
        for (a, b) in self.b.iter_mut().zip(&o.b) {
            *a += b;
        }
        self.hg.add(&o.hg);
        self.n += o.n;
        self.sse += o.sse;
        self
    }
}

/// What one linearisation gives the solver.
struct Linearization {
    h: Matrix6<f64>,
    b: Vector6<f64>,
    hg: Matrix6<f64>,
    n: usize,
    sse: f64,
}

impl From<Accum> for Linearization {
    fn from(a: Accum) -> Self {
        Linearization { h: a.h.to_matrix(), b: to_vector(&a.b), hg: a.hg.to_matrix(), n: a.n, sse: a.sse }
    }
}

impl<'a> GaussNewton<'a> {
    /// Registers `points` (RGB frame) starting at `initial`, matching within `threshold_m`
    /// metres over `radius_voxels` map voxels around each point, for at most `max_iterations`.
    pub fn align(
        &self,
        points: &[FramePoint],
        initial: Isometry3<f64>,
        threshold_m: f64,
        radius_voxels: i32,
        max_iterations: usize,
    ) -> Alignment {
        let mut pose = initial;
        let mut last = Linearization { h: Matrix6::zeros(), b: Vector6::zeros(), hg: Matrix6::zeros(), n: 0, sse: 0.0 };
        let mut iterations = 0;
        // Each point's map voxels, kept over the iterations (read at radius 1, the odometry's stages).
        let mut hoods = vec![Neighbourhood::default(); points.len()];
        for _ in 0..max_iterations {
            iterations += 1;
            last = self.linearize(points, &mut hoods, &pose, threshold_m, radius_voxels);
            let (mut h, mut b) = (last.h, last.b);
            if let Some((term, level)) = &self.direct {
                let d = term.linearize(&pose, *level);
                h += d.h;
                b += d.b;
                last.h += d.h;
            }
            if let Some(prior) = &self.prior {
                let e = pose_error(&pose, &prior.predicted);
                for k in 0..6 {
                    h[(k, k)] += prior.information[k];
                    b[k] += prior.information[k] * e[k];
                }
            }
            if last.n < 6 {
                break;
            }
            let Some(dx) = solve(&h, &b) else { break };
            let update = Isometry3::new(Vector3::new(dx[0], dx[1], dx[2]), Vector3::new(dx[3], dx[4], dx[5]));
            pose = update * pose;
            if dx.norm() < self.min_update {
                break;
            }
        }
        Alignment {
            world_from_rgb: pose,
            iterations,
            correspondences: last.n,
            points: points.len(),
            geometric_sse: last.sse,
            hessian_geometric: last.hg,
            hessian: last.h,
        }
    }

    /// The normal equations at `pose`; `hoods`, one per point, keeps each point's map voxels
    /// between calls (at radius 1).
    fn linearize(
        &self,
        points: &[FramePoint],
        hoods: &mut [Neighbourhood<'a>],
        pose: &Isometry3<f64>,
        threshold_m: f64,
        radius_voxels: i32,
    ) -> Linearization {
        // Rotation matrices, built once: 9 multiplies per point instead of a quaternion rotation.
        let (rot, trans) = (pose.rotation.to_rotation_matrix(), pose.translation.vector);
        let (rot32, trans32) = (rot.cast::<f32>(), trans.cast::<f32>());
        let thr = threshold_m as f32;
        let kernels: Vec<_> = self.residuals.iter().map(|r| (r.kernel(), r.weight2(), r.is_geometric())).collect();
        let map: &'a LocalMap = self.map;
        let cached = radius_voxels == 1;
        points
            .par_chunks(CHUNK)
            .zip(hoods.par_chunks_mut(CHUNK))
            .map(|(chunk, hood_chunk)| {
                let mut acc = Accum::default();
                for (p, hood) in chunk.iter().zip(hood_chunk.iter_mut()) {
                    let q32 = rot32 * p.position + trans32;
                    let found =
                        if cached { map.nearest_within_cached(&q32, thr, hood) } else { map.nearest_within(&q32, radius_voxels, thr) };
                    let Some((target, _)) = found else { continue };
                    let q = rot * p.position.cast::<f64>() + trans;
                    acc.n += 1;
                    for (res, (kernel, w2, geometric)) in self.residuals.iter().zip(&kernels) {
                        let Some(l) = res.linearize(p, &q, rot.matrix(), target) else { continue };
                        let w = kernel.weight(l.r * l.scale) * w2 * l.scale * l.scale;
                        let j: [f64; 6] = l.j.into();
                        if *geometric {
                            acc.h.add_weighted_outer_twice(&mut acc.hg, &j, w);
                            acc.sse += l.r * l.r;
                        } else {
                            acc.h.add_weighted_outer(&j, w);
                        }
                        add_weighted(&mut acc.b, &j, w, l.r);
                    }
                }
                acc
            })
            // Chunk sums in chunk order, then added up sequentially: the same result whatever
            // thread ran which chunk.
            .collect::<Vec<Accum>>()
            .into_iter()
            .fold(Accum::default(), Accum::merge)
            .into()
    }
}

/// The 6-vector (translation, rotation vector) of `pose · predicted⁻¹`.
fn pose_error(pose: &Isometry3<f64>, predicted: &Isometry3<f64>) -> Vector6<f64> {
    let d = pose * predicted.inverse();
    let t = d.translation.vector;
    let r = d.rotation.scaled_axis();
    Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z)
}

/// Solves `H dx = -b` (Cholesky, falling back to LU); `None` when singular.
fn solve(h: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    let dx = match h.cholesky() {
        Some(c) => c.solve(&(-b)),
        None => h.lu().solve(&(-b))?,
    };
    dx.iter().all(|v| v.is_finite()).then_some(dx)
}
