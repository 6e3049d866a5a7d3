//! End-to-end checks of the simulator against its own ground truth.

use nalgebra::{Point2, Point3};

use super::*;
use crate::frames::SensorMessage;
use crate::rig::Spectrum;
use crate::source::FrameSource;
use crate::stamp::Stamp;

fn sim(frames: usize, seed: u64) -> Simulator {
    Simulator::new(SimConfig { frames, seed, ..SimConfig::default() }).expect("toilet exists")
}

/// The first stamp of camera `s` at which world point `p` (on a surface with normal `n`) is seen
/// unoccluded, within `max_m`, at least `margin` pixels inside the image.
fn first_view(sim: &Simulator, s: Spectrum, p: &Point3<f64>, max_m: f64, margin: f64) -> Option<(Stamp, Point2<f64>)> {
    let cam = &sim.rig().camera(s).expect("camera").camera;
    sim.stamps(s).iter().find_map(|&st| {
        let world_from_cam = sim.world_from_camera(s, st);
        let q = world_from_cam.inverse() * p;
        let px = cam.project(&q)?;
        let inside = px.x > margin && px.y > margin && px.x < cam.width as f64 - 1.0 - margin && px.y < cam.height as f64 - 1.0 - margin;
        let origin = Point3::from(world_from_cam.translation.vector);
        let dir = (p - origin).normalize();
        let visible = sim.scene().cast(&origin, &dir, 20.0).is_some_and(|h| (h.point - p).norm() < 0.01);
        (inside && visible && q.z < max_m).then_some((st, px))
    })
}

#[test]
fn depth_reprojects_onto_the_true_geometry_within_the_noise_model() {
    let sim = sim(3, 1);
    let frame = sim.render_rgbd(1).expect("frame 1");
    let stamp = frame.stamp();
    let truth = sim.truth(Spectrum::Rgb, stamp);
    let cam = &sim.rig().rgb.camera;
    let world_from_rgb = sim.world_from_rgb(stamp);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (mut n, mut sum2, mut worst_geom) = (0usize, 0.0f64, 0.0f64);
    for v in (0..h).step_by(3) {
        for u in (0..w).step_by(3) {
            let z = *frame.depth.image.at(u, v);
            if !crate::frames::DepthFrame::is_valid(z) {
                continue;
            }
            let i = v * w + u;
            let z_true = truth.depth_m[i] as f64;
            // The camera model's unprojection at the true depth lands on the ray-cast surface point.
            let p = world_from_rgb * cam.unproject(Point2::new(u as f64, v as f64), z_true);
            let t = truth.point[i];
            worst_geom = worst_geom.max((p - Point3::new(t[0] as f64, t[1] as f64, t[2] as f64)).norm());
            let sigma = 0.0015 * z_true * z_true;
            sum2 += ((z as f64 - z_true) / sigma).powi(2);
            n += 1;
        }
    }
    assert!(n > 10_000, "too few valid depths: {n}");
    assert!(worst_geom < 2e-4, "unprojection misses the surface by {worst_geom} m");
    let rms = (sum2 / n as f64).sqrt();
    assert!((0.8..1.2).contains(&rms), "depth error is {rms} sigma of the noise model");
    let valid = frame.depth.valid_count() as f64 / (w * h) as f64;
    assert!(valid > 0.7 && valid < 0.999, "valid fraction {valid}: holes at edges and grazing angles expected");
}

#[test]
fn hand_print_temperature_lands_where_the_rig_says() {
    let sim = sim(300, 1);
    let regions = sim.regions();
    let mut checked = 0;
    for r in regions.iter().filter(|r| r.label == "hand_print") {
        let c = Point3::from(r.centroid);
        let Some((stamp, px)) = first_view(&sim, Spectrum::Thermal, &c, 2.0, 3.0) else { continue };
        let i = sim.stamps(Spectrum::Thermal).iter().position(|&s| s == stamp).expect("stamp");
        let frame = sim.render_thermal(i).expect("thermal frame");
        let t = *frame.kelvin.at(px.x.round() as usize, px.y.round() as usize) as f64;
        let peak = r.kelvin.expect("hand prints carry their temperature");
        let expected_rise = (peak - sim.scene().ambient_kelvin) * (-sim.sim_time(stamp) / 300.0).exp(); // slowest tau is 180 s
        assert!(t > sim.scene().ambient_kelvin + 0.4 * expected_rise, "{}: {t} K at its projected centroid {px:?}", r.id);
        checked += 1;
    }
    assert!(checked >= 1, "no hand print seen by the thermal camera during the walk");
}

#[test]
fn stains_are_invisible_in_rgb_but_visible_in_uv() {
    let sim = sim(300, 1);
    let stain = sim.regions().into_iter().find(|r| r.id == "stain_floor_left").expect("stain");
    let c = Point3::from(stain.centroid);
    let (stamp, px) = first_view(&sim, Spectrum::Uv, &c, 2.5, 10.0).expect("the walk sees the stain");
    // RGB: the same scene without any decal renders identical radiance.
    let scene = sim.scene();
    let bare = scene::Scene::new(
        &scene.name,
        scene.objects.clone(),
        vec![],
        scene.room,
        scene.ambient_kelvin,
        scene.light,
        vec![],
        scene.flat_wall,
    );
    let lut = raycast::RayLut::new(&sim.rig().rgb.camera);
    let ch = raycast::Channels { rgb: true, thermal: false, uv: true };
    let pose = sim.world_from_rgb(stamp);
    let with = raycast::render_truth(scene, &lut, &pose, 0.0, ch);
    let without = raycast::render_truth(&bare, &lut, &pose, 0.0, ch);
    assert_eq!(with.rgb, without.rgb);
    assert!(with.uv.iter().zip(&without.uv).filter(|(a, b)| *a > *b).count() > 200, "the stain shows in the UV truth");
    // UV: the noisy UV frame is clearly brighter on the stain than on bare floor 25 cm away.
    let i = sim.stamps(Spectrum::Uv).iter().position(|&s| s == stamp).expect("stamp");
    let frame = sim.render_uv(i).expect("uv frame");
    let uv_cam = sim.rig().uv.as_ref().expect("uv");
    let off = sim.world_from_camera(Spectrum::Uv, stamp).inverse() * (c + nalgebra::Vector3::new(0.0, -0.25, 0.0));
    let off_px = uv_cam.camera.project(&off).expect("in front");
    let mean = |p: Point2<f64>| {
        let mut s = 0.0;
        for dv in -3i64..=3 {
            for du in -3i64..=3 {
                s += frame.intensity.get((p.x.round() as i64 + du) as usize, (p.y.round() as i64 + dv) as usize).copied().unwrap_or(0.0);
            }
        }
        s / 49.0
    };
    let (on, bare_floor) = (mean(px), mean(off_px));
    assert!(on > bare_floor + 10.0, "stain {on} counts vs floor {bare_floor}");
}

#[test]
fn same_seed_same_bytes_and_clocks_are_independent() {
    let mut a = sim(2, 7);
    let mut b = sim(2, 7);
    let ma: Vec<SensorMessage> = (0..4).map(|_| a.next_message().expect("msg").expect("ok")).collect();
    let mb: Vec<SensorMessage> = (0..4).map(|_| b.next_message().expect("msg").expect("ok")).collect();
    assert_eq!(ma, mb);
    let stamps: Vec<i64> = ma.iter().map(|m| m.stamp().0).collect();
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]), "stamp order");
    let s = sim(300, 7);
    let th = s.stamps(Spectrum::Thermal);
    let rate = (th.len() - 1) as f64 / th[th.len() - 1].secs_since(th[0]);
    assert!((rate - 8.7).abs() < 0.01);
    let uv_skew = s.stamps(Spectrum::Uv)[0].secs_since(s.stamps(Spectrum::Rgb)[0]);
    assert!(uv_skew > 0.005 && uv_skew < 0.03);
    // Each camera is rendered at the rig pose of its own capture time.
    let d = s.world_from_rgb(s.stamps(Spectrum::Uv)[5]).inverse() * s.world_from_rgb(s.stamps(Spectrum::Rgb)[5]);
    assert!(d.translation.vector.norm() > 1e-5);
}
