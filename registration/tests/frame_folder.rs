//! A frame folder round trip: a fused cloud on a distorted camera's grid, written undistorted
//! (`trace_sim_odometry --export-frames`), reads back (`eval_odometry folder`) as the same
//! surface on the ideal camera, with its true pose; a bad `camera.txt` is a clear error.

#[path = "support/datasets.rs"]
mod datasets;
#[path = "support/frame_folder.rs"]
mod frame_folder;

use nalgebra::{Isometry3, Point2, Vector3};
use registration::cloud::flags;
use registration::FusedCloud;
use sensors::{PinholeCamera, Stamp, Trajectory};

/// Depth of the slanted wall the cloud sees on the optical axis, metres.
const WALL_M: f64 = 1.25;
/// The wall's slope: z = WALL_M + SLOPE · x.
const SLOPE: f64 = 0.3;

/// A camera with strong barrel distortion (the simulated thermal camera's): up to ~4 px at the
/// image's edges, so that a frame copied without undistortion fails the checks below.
fn distorted_camera() -> PinholeCamera {
    PinholeCamera::ideal(64, 48, 50.0, 50.2, 32.5, 23.8).with_distortion([-0.284, 0.113, 0.0018, -0.0012, -0.016])
}

/// Depth of the wall along the ray through normalised coordinate `xn`, metres.
fn wall_depth(xn: f64) -> f64 {
    WALL_M / (1.0 - SLOPE * xn)
}

/// Colour of the wall seen along the ray `(xn, yn)`: it encodes the ray, so a resampling error shows.
fn wall_colour(xn: f64, yn: f64) -> [i32; 2] {
    [(128.0 + 150.0 * xn) as i32, (128.0 + 150.0 * yn) as i32]
}

/// The wall seen by `camera`.
fn wall_cloud(camera: &PinholeCamera) -> FusedCloud {
    let mut c = FusedCloud::new(camera.width, camera.height);
    c.stamp = Stamp::from_secs(0.5);
    for v in 0..camera.height as usize {
        for u in 0..camera.width as usize {
            let i = v * camera.width as usize + u;
            let ray = camera.unproject(Point2::new(u as f64, v as f64), 1.0);
            let p = ray * wall_depth(ray.x);
            c.position[i] = [p.x as f32, p.y as f32, p.z as f32];
            c.flags[i] |= flags::VALID_DEPTH;
            let [r, g] = wall_colour(ray.x, ray.y);
            c.rgb[i] = [r as u8, g as u8, 60];
        }
    }
    c
}

#[test]
fn an_exported_frame_reads_back_as_the_same_wall_on_the_ideal_camera() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let camera = distorted_camera();
    let cloud = wall_cloud(&camera);
    frame_folder::create(dir.path(), &camera).expect("folder created");
    frame_folder::write_frame(dir.path(), 0, &camera, &cloud).expect("frame written");
    let pose = Isometry3::new(Vector3::new(0.3, -0.1, 1.0), Vector3::new(0.0, 0.2, 0.05));
    let mut truth = Trajectory::default();
    truth.push(cloud.stamp, pose);
    truth.save(&dir.path().join("groundtruth.tum")).expect("poses written");

    let seq = datasets::folder(dir.path(), usize::MAX).expect("folder read");
    assert_eq!(seq.frames.len(), 1);
    let ideal = &seq.camera;
    assert_eq!(ideal.distortion, [0.0; 5]);
    assert_eq!((ideal.fx, ideal.fy, ideal.cx, ideal.cy), (camera.fx, camera.fy, camera.cx, camera.cy));
    let back = &seq.ground_truth.world_from_rgb[0];
    assert!((back.translation.vector - pose.translation.vector).norm() < 1e-6);
    assert!(back.rotation.angle_to(&pose.rotation) < 1e-6);

    let read = seq.cloud(&ideal.undistort_lut(), 0).expect("frame read");
    let (w, h) = (ideal.width as usize, ideal.height as usize);
    let mut checked = 0;
    for v in 2..h - 2 {
        for u in 2..w - 2 {
            let i = v * w + u;
            let p = read.position[i];
            if !p[2].is_finite() {
                continue;
            }
            // On the ideal camera pixel (u, v) sees the wall along its pinhole ray: the depth is
            // interpolated between the four source pixels around where the distorted camera sees
            // that ray, so it is the ray's own to well under a millimetre (the PNG's step is
            // 0.2 mm; the nearest source pixel's depth is up to 11 mm a pixel off at the edges
            // here, and without undistortion the ray is up to ~4 px off, 3-4 cm).
            let xn = (u as f64 - ideal.cx) / ideal.fx;
            let yn = (v as f64 - ideal.cy) / ideal.fy;
            assert!((p[2] as f64 - wall_depth(xn)).abs() <= 5e-4, "depth {} at ({u}, {v}), the ray's {}", p[2], wall_depth(xn));
            // Its colour is the one the distorted image had on the same ray (bilinear: within 2
            // counts; 3 counts a pixel here, so ~12 without undistortion).
            let want = wall_colour(xn, yn);
            let got = read.rgb[i];
            assert!((got[0] as i32 - want[0]).abs() <= 2 && (got[1] as i32 - want[1]).abs() <= 2, "({u}, {v}): {got:?} vs {want:?}");
            checked += 1;
        }
    }
    // Every inner pixel whose ray the distorted camera saw has depth (the corners may not).
    assert!(checked > (w - 4) * (h - 4) * 9 / 10, "only {checked} pixels read back");
}

#[test]
fn a_folder_with_a_bad_camera_file_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    std::fs::write(dir.path().join("camera.txt"), "640 480 525\n").expect("written");
    let e = datasets::folder(dir.path(), usize::MAX).err().expect("an error");
    assert!(e.contains("camera.txt") && e.contains("width height fx fy cx cy"), "{e}");
    let missing = tempfile::tempdir().expect("a temporary folder");
    let e = datasets::folder(missing.path(), usize::MAX).err().expect("an error");
    assert!(e.contains("camera.txt"), "{e}");
}

#[test]
fn depth_is_not_interpolated_across_a_depth_edge() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let camera = distorted_camera();
    let mut cloud = wall_cloud(&camera);
    // A second wall 0.5 m behind the first on the image's right half.
    let w = camera.width as usize;
    for (i, p) in cloud.position.iter_mut().enumerate() {
        if i % w >= w / 2 {
            let s = (p[2] + 0.5) / p[2];
            *p = [p[0] * s, p[1] * s, p[2] * s];
        }
    }
    frame_folder::create(dir.path(), &camera).expect("folder created");
    frame_folder::write_frame(dir.path(), 0, &camera, &cloud).expect("frame written");
    let mut truth = Trajectory::default();
    truth.push(cloud.stamp, Isometry3::identity());
    truth.save(&dir.path().join("groundtruth.tum")).expect("poses written");
    let seq = datasets::folder(dir.path(), usize::MAX).expect("folder read");
    let ideal = &seq.camera;
    let read = seq.cloud(&ideal.undistort_lut(), 0).expect("frame read");
    let (mut near, mut far) = (0, 0);
    for v in 0..ideal.height as usize {
        for u in 0..ideal.width as usize {
            let z = read.position[v * w + u][2] as f64;
            if !z.is_finite() {
                continue;
            }
            // Every depth lies on one of the two walls along its ray, none in the gap between them.
            let xn = (u as f64 - ideal.cx) / ideal.fx;
            let (a, b) = (wall_depth(xn), wall_depth(xn) + 0.5);
            if (z - a).abs() <= 2e-3 {
                near += 1;
            } else if (z - b).abs() <= 0.05 {
                far += 1;
            } else {
                panic!("depth {z} at ({u}, {v}) is on neither wall ({a}, {b})");
            }
        }
    }
    assert!(near > 100 && far > 100, "{near} near and {far} far pixels");
}
