//! `spectramap calibrate`: calibrates the rig from circle-grid board images (issue 4).

use std::path::PathBuf;

use anyhow::Context;
use calib::{calibrate_rig, CalibConfig, CalibInput};
use sensors::{Board, Spectrum};

use crate::exit;

/// Arguments of `spectramap calibrate`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example: spectramap calibrate --board calib/board.json --rgb calib/rgb --thermal calib/thermal --uv calib/uv --out rig.json --report calib_report\n\
Images pair across folders by file stem (rgb/007.png with thermal/007.png). Any subset of the cameras works; \
without --rgb the output holds intrinsics only (\"reference\": null)."
)]
pub struct Args {
    /// The board description (board.json: pattern, pattern_size, spacing_m, hole_diameter_m).
    #[arg(long)]
    pub board: PathBuf,
    /// Folder of RGB board images (PNG/JPEG).
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// Folder of thermal board images (8- or 16-bit grey PNG).
    #[arg(long)]
    pub thermal: Option<PathBuf>,
    /// Folder of UV board images.
    #[arg(long)]
    pub uv: Option<PathBuf>,
    /// Where to write the rig JSON.
    #[arg(long)]
    pub out: PathBuf,
    /// Folder for report.json, per-view overlays with residuals, and coverage images.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Also write OpenCV FileStorage YAML: a folder (one `<camera>.yaml` each) or, for a single camera, a file.
    #[arg(long)]
    pub opencv_yaml: Option<PathBuf>,
}

/// Runs `spectramap calibrate`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let board = Board::load(&args.board).with_context(|| format!("reading the board {}", args.board.display()))?;
    let load = |dir: &Option<PathBuf>, name: &str| -> anyhow::Result<calib::dataset::Views> {
        match dir {
            Some(d) => Ok(calib::dataset::load_folder(d, name)?),
            None => Ok(Vec::new()),
        }
    };
    let input = CalibInput { board, rgb: load(&args.rgb, "rgb")?, thermal: load(&args.thermal, "thermal")?, uv: load(&args.uv, "uv")? };
    if input.rgb.is_empty() && input.thermal.is_empty() && input.uv.is_empty() {
        anyhow::bail!("give at least one of --rgb, --thermal, --uv");
    }
    let result = calibrate_rig(&input, &CalibConfig::default())?;

    let json = serde_json::to_string_pretty(&result.to_json())?;
    ensure_parent(&args.out)?;
    sensors::fsutil::write_atomic(&args.out, json.as_bytes()).with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(path) = &args.opencv_yaml {
        write_opencv_yaml(path, &result)?;
    }
    if let Some(dir) = &args.report {
        calib::report::write_report(dir, &input, &result)?;
    }
    if !quiet {
        for c in &result.report.cameras {
            println!(
                "{:8} {:>3}/{:<3} views detected, {:>3} used, RMS {:.3} px, fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
                c.camera,
                c.detected,
                c.images,
                c.used,
                c.rms_px,
                c.intrinsics["fx"],
                c.intrinsics["fy"],
                c.intrinsics["cx"],
                c.intrinsics["cy"]
            );
        }
        println!("wrote {}", args.out.display());
    }
    Ok(exit::OK)
}

/// OpenCV YAML per calibrated camera: a folder gets `<camera>.yaml`; a file path is used as is
/// when exactly one camera was calibrated.
fn write_opencv_yaml(path: &std::path::Path, result: &calib::CalibResult) -> anyhow::Result<()> {
    let yamls: Vec<(Spectrum, String)> = result
        .cameras
        .iter()
        .filter_map(|(s, c)| {
            let text = match &result.rig {
                Some(r) => r.opencv_yaml(*s)?,
                None => {
                    // No RGB: the camera alone (identity R, zero T).
                    let mut r = sensors::Rig::rgbd_only(c.camera.clone());
                    r.rgb.camera = c.camera.clone();
                    r.opencv_yaml(Spectrum::Rgb)?.replacen("camera_name: rgb", &format!("camera_name: {}", s.name()), 1)
                }
            };
            Some((*s, text))
        })
        .collect();
    let is_file = path.extension().is_some_and(|e| e == "yaml" || e == "yml");
    if is_file {
        if yamls.len() != 1 {
            anyhow::bail!(
                "--opencv-yaml {}: a single file holds one camera but {} were calibrated; give a folder",
                path.display(),
                yamls.len()
            );
        }
        ensure_parent(path)?;
        sensors::fsutil::write_atomic(path, yamls[0].1.as_bytes())?;
    } else {
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        for (s, text) in &yamls {
            sensors::fsutil::write_atomic(&path.join(format!("{}.yaml", s.name())), text.as_bytes())?;
        }
    }
    Ok(())
}

/// Creates the folder a file will be written into.
fn ensure_parent(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}
