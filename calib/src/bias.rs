//! Perspective bias of circle centres: the centroid of an imaged hole is the centre of the
//! projected ellipse (bent by distortion), not the projection of the hole's centre. With a
//! first calibration, the offset of each hole is predicted by projecting its rim and taking the
//! area centroid of the polygon; subtracting it turns detected centroids into detected centres.

use nalgebra::{Isometry3, Point2, Point3, Vector2};

use crate::projection::{project, Intrinsics};

/// Points on the rim used for the projected-ellipse centroid.
const RIM_SAMPLES: usize = 64;

/// Area centroid of the imaged hole minus the projected hole centre, pixels.
pub fn centroid_offset(k: &Intrinsics, cam_from_board: &Isometry3<f64>, centre: &Point3<f64>, radius_m: f64) -> Option<Vector2<f64>> {
    let c = project(k, &(cam_from_board * centre).coords)?.uv;
    let mut rim = Vec::with_capacity(RIM_SAMPLES);
    for i in 0..RIM_SAMPLES {
        let a = i as f64 / RIM_SAMPLES as f64 * std::f64::consts::TAU;
        let p = Point3::new(centre.x + radius_m * a.cos(), centre.y + radius_m * a.sin(), centre.z);
        rim.push(project(k, &(cam_from_board * p).coords)?.uv);
    }
    polygon_centroid(&rim).map(|g| g - c)
}

/// Area centroid of a simple polygon (shoelace), relative to its first vertex for precision.
fn polygon_centroid(poly: &[Point2<f64>]) -> Option<Point2<f64>> {
    let o = poly.first()?;
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..poly.len() {
        let p = poly[i] - o;
        let q = poly[(i + 1) % poly.len()] - o;
        let cross = p.x * q.y - q.x * p.y;
        a += cross;
        cx += (p.x + q.x) * cross;
        cy += (p.y + q.y) * cross;
    }
    (a.abs() > 1e-12).then(|| Point2::new(o.x + cx / (3.0 * a), o.y + cy / (3.0 * a)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn tilted_hole_centroid_moves_away_from_the_centre() {
        let k: Intrinsics = [600.0, 600.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let facing = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::zeros());
        let o = centroid_offset(&k, &facing, &Point3::origin(), 0.011).expect("visible");
        assert!(o.norm() < 1e-6, "facing hole has no bias, got {o}");
        let tilted = Isometry3::new(Vector3::new(0.0, 0.0, 0.5), Vector3::new(0.0, 0.7, 0.0));
        let o = centroid_offset(&k, &tilted, &Point3::new(0.1, 0.0, 0.0), 0.011).expect("visible");
        assert!(o.norm() > 0.01 && o.norm() < 1.0, "bias {o}");
    }
}
