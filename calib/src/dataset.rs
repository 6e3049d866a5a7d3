//! Reading a camera's folder of board images: PNG (8- or 16-bit grey, RGB, RGBA) or JPEG,
//! converted to grey `f32` in the file's own units (16-bit thermal counts stay counts), listed
//! by file stem so the three cameras' images pair by name.

use std::path::Path;

use sensors::Image;

use crate::error::{CalibError, Result};

/// Image file extensions read from a folder.
const EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// One camera's images: `(file stem, grey image)`, sorted by stem.
pub type Views = Vec<(String, Image<f32>)>;

/// Reads every image in `dir` for `camera`; all must have the same size. Errors name the camera,
/// the file and why.
pub fn load_folder(dir: &Path, camera: &str) -> Result<Views> {
    let read_err = |path: &Path, reason: String| CalibError::Read { camera: camera.into(), path: path.to_path_buf(), reason };
    if !dir.is_dir() {
        return Err(read_err(dir, "folder does not exist (or is not a folder)".into()));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| read_err(dir, e.to_string()))?;
    let mut files = Vec::new();
    for e in entries {
        let p = e.map_err(|e| read_err(dir, e.to_string()))?.path();
        let ext = p.extension().and_then(|x| x.to_str()).map(|x| x.to_ascii_lowercase());
        if p.is_file() && ext.is_some_and(|x| EXTENSIONS.contains(&x.as_str())) {
            files.push(p);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(read_err(dir, "no PNG or JPEG images in the folder".into()));
    }
    let mut views: Views = Vec::with_capacity(files.len());
    for p in files {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        let img = load_grey(&p).map_err(|r| read_err(&p, r))?;
        if let Some((_, first)) = views.first() {
            if (first.width, first.height) != (img.width, img.height) {
                return Err(CalibError::SizeMismatch {
                    camera: camera.into(),
                    file: p.display().to_string(),
                    got_w: img.width,
                    got_h: img.height,
                    want_w: first.width,
                    want_h: first.height,
                });
            }
        }
        if views.iter().any(|(s, _)| *s == stem) {
            return Err(read_err(&p, format!("two images share the stem `{stem}`; images pair across cameras by stem")));
        }
        views.push((stem, img));
    }
    Ok(views)
}

/// Decodes one image file to grey `f32` (luma for colour images; 16-bit values kept as counts).
pub fn load_grey(path: &Path) -> std::result::Result<Image<f32>, String> {
    let dynimg = image::ImageReader::open(path)
        .map_err(|e| e.to_string())?
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .decode()
        .map_err(|e| format!("not a readable image: {e}"))?;
    Ok(from_dynamic(&dynimg))
}

/// Converts a decoded image to grey `f32` (16-bit grey keeps its counts; colour becomes Rec. 601 luma).
pub fn from_dynamic(img: &image::DynamicImage) -> Image<f32> {
    use image::DynamicImage as D;
    let (w, h) = (img.width(), img.height());
    let data: Vec<f32> = match img {
        D::ImageLuma8(g) => g.as_raw().iter().map(|&x| x as f32).collect(),
        D::ImageLuma16(g) => g.as_raw().iter().map(|&x| x as f32).collect(),
        D::ImageLumaA16(_) | D::ImageRgb16(_) | D::ImageRgba16(_) => img.to_luma16().as_raw().iter().map(|&x| x as f32).collect(),
        D::ImageRgb32F(_) | D::ImageRgba32F(_) => img.to_luma32f().as_raw().to_vec(),
        _ => img.to_luma8().as_raw().iter().map(|&x| x as f32).collect(),
    };
    Image { width: w, height: h, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_camera_and_file() {
        let dir = tempfile::tempdir().expect("tmp");
        let e = load_folder(&dir.path().join("nope"), "thermal").unwrap_err().to_string();
        assert!(e.contains("thermal") && e.contains("nope") && e.contains("does not exist"), "{e}");
        let e = load_folder(dir.path(), "uv").unwrap_err().to_string();
        assert!(e.contains("no PNG"), "{e}");
        std::fs::write(dir.path().join("000.png"), b"not a png").expect("write");
        let e = load_folder(dir.path(), "uv").unwrap_err().to_string();
        assert!(e.contains("000.png") && e.contains("not a readable image"), "{e}");
        std::fs::remove_file(dir.path().join("000.png")).expect("rm");
        image::GrayImage::new(16, 12).save(dir.path().join("000.png")).expect("save");
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(16, 10, image::Luma([30000u16]))
            .save(dir.path().join("001.png"))
            .expect("save");
        let e = load_folder(dir.path(), "thermal").unwrap_err().to_string();
        assert!(e.contains("001.png") && e.contains("16x10") && e.contains("16x12"), "{e}");
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(16, 12, image::Luma([30000u16]))
            .save(dir.path().join("001.png"))
            .expect("save");
        let v = load_folder(dir.path(), "thermal").expect("loads");
        assert_eq!(v[1].0, "001");
        assert_eq!(*v[1].1.at(3, 3), 30000.0);
    }
}
