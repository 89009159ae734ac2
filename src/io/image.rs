//! Reading RGB images, depth maps (16-bit PNG in depth units, float32 TIFF or `.npy` in metres)
//! mask images and whole RGB-D frames; writing PNGs atomically.

use crate::core::error::{Error, Result};
use crate::frame::{check_side, has_depth, Mask, RgbdFrame, MAX_SIDE};
use std::io::Cursor;
use std::path::Path;

/// Decodes an image file, its size read from the header and checked against [`MAX_SIDE`] first
/// (and the decoder held to it), so that no header can make it allocate more than that.
fn open_image(path: &Path, what: &str) -> Result<image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::Input(format!("cannot read {what} {}: {e}", path.display())))?;
    let unreadable =
        |e: image::ImageError| Error::Input(format!("{what} {} is not a readable image: {e}", path.display()));
    let reader = || {
        image::ImageReader::new(Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| Error::Input(format!("cannot read {what} {}: {e}", path.display())))
    };
    let (w, h) = reader()?.into_dimensions().map_err(unreadable)?;
    check_side(w as usize, h as usize, &format!("{what} {}", path.display()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE as u32);
    limits.max_image_height = Some(MAX_SIDE as u32);
    let mut decoder = reader()?;
    decoder.limits(limits);
    decoder.decode().map_err(unreadable)
}

/// An 8-bit RGB image: (width, height, interleaved RGB).
pub fn read_rgb(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let img = open_image(path, "RGB image")?.to_rgb8();
    Ok((img.width() as usize, img.height() as usize, img.into_raw()))
}

/// A depth map in metres: (width, height, values). A PNG must be 16-bit single-channel and is
/// multiplied by `png_scale` (metres per unit, 0.001 for millimetres); a `.tif`/`.tiff` must be
/// float32 metres; a `.npy` holds an `H x W` (or `H x W x 1`) array in metres.
pub fn read_depth(path: &Path, png_scale: f32) -> Result<(usize, usize, Vec<f32>)> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_lowercase();
    match ext.as_str() {
        "npy" => {
            let t = crate::io::npy::read_npy(path)?;
            let s = t.shape();
            let ok = s.len() == 2 || (s.len() == 3 && s[2] == 1);
            if !ok {
                return Err(Error::Input(format!("depth {} has shape {s:?}, expected H x W", path.display())));
            }
            check_side(s[1], s[0], &format!("depth {}", path.display()))?;
            Ok((s[1], s[0], t.into_data()))
        }
        "tif" | "tiff" => read_tiff_depth(path),
        _ => {
            let img = open_image(path, "depth image")?;
            match img {
                image::DynamicImage::ImageLuma16(g) => {
                    let (w, h) = (g.width() as usize, g.height() as usize);
                    Ok((w, h, g.into_raw().into_iter().map(|v| v as f32 * png_scale).collect()))
                }
                other => Err(Error::Input(format!(
                    "depth {} is a {:?} image; expected a 16-bit single-channel PNG (depth units, --depth-scale metres each), a float32 TIFF or a .npy in metres",
                    path.display(),
                    other.color()
                ))),
            }
        }
    }
}

fn read_tiff_depth(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let bad = |m: String| Error::Input(format!("depth {}: {m}", path.display()));
    let file =
        std::fs::File::open(path).map_err(|e| Error::Input(format!("cannot read depth {}: {e}", path.display())))?;
    let mut dec = tiff::decoder::Decoder::new(std::io::BufReader::new(file)).map_err(|e| bad(e.to_string()))?;
    let (w, h) = dec.dimensions().map_err(|e| bad(e.to_string()))?;
    check_side(w as usize, h as usize, &format!("depth {}", path.display()))?;
    let data = match dec.read_image().map_err(|e| bad(e.to_string()))? {
        tiff::decoder::DecodingResult::F32(v) => v,
        tiff::decoder::DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        _ => return Err(bad("expected a float32 TIFF in metres".into())),
    };
    if data.len() != (w * h) as usize {
        return Err(bad(format!("{} values for {w} x {h}: not a single-channel image", data.len())));
    }
    Ok((w as usize, h as usize, data))
}

/// A mask image (any format; non-zero pixels are set) that must be `width x height`.
pub fn read_mask(path: &Path, width: usize, height: usize) -> Result<Mask> {
    let img = open_image(path, "mask")?.to_luma8();
    if (img.width() as usize, img.height() as usize) != (width, height) {
        return Err(Error::Input(format!(
            "mask {} is {} x {}, the image is {width} x {height}",
            path.display(),
            img.width(),
            img.height()
        )));
    }
    Mask::new(width, height, img.into_raw().into_iter().map(|v| v > 0).collect())
}

/// An instance-id image (8- or 16-bit, 0 = background) that must be `width x height`.
pub fn read_ids(path: &Path, width: usize, height: usize) -> Result<Vec<u32>> {
    let img = open_image(path, "instance mask")?;
    if (img.width() as usize, img.height() as usize) != (width, height) {
        return Err(Error::Input(format!(
            "instance mask {} is {} x {}, the image is {width} x {height}",
            path.display(),
            img.width(),
            img.height()
        )));
    }
    Ok(match img {
        image::DynamicImage::ImageLuma8(g) => g.into_raw().into_iter().map(u32::from).collect(),
        other => other.to_luma16().into_raw().into_iter().map(u32::from).collect(),
    })
}

/// Writes an RGB image as PNG through a temporary file.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| Error::Input(format!("cannot encode {}: {e}", path.display())))?;
    crate::io::files::write_atomic(path, &bytes)
}

/// Reads the RGB and depth files into a frame (depth holes kept), checking that they have the
/// same size and that the depth has at least one valid pixel.
pub fn read_frame(rgb: &Path, depth: &Path, depth_scale: f32) -> Result<RgbdFrame> {
    let (w, h, rgb_data) = read_rgb(rgb)?;
    let d = read_depth_of(depth, depth_scale, (w, h), rgb)?;
    RgbdFrame::new(w, h, rgb_data, d)
}

/// Reads the depth image that belongs to the RGB image `rgb` of `size` (width, height): fails
/// unless it has that size and at least one valid pixel.
pub fn read_depth_of(depth: &Path, depth_scale: f32, size: (usize, usize), rgb: &Path) -> Result<Vec<f32>> {
    let (dw, dh, d) = read_depth(depth, depth_scale)?;
    let (w, h) = size;
    if (dw, dh) != (w, h) {
        return Err(Error::Input(format!(
            "RGB {} is {w} x {h} but depth {} is {dw} x {dh}",
            rgb.display(),
            depth.display()
        )));
    }
    if !d.iter().any(|&v| has_depth(v)) {
        return Err(Error::Input(format!("depth {} has no valid pixel (all zero or NaN)", depth.display())));
    }
    Ok(d)
}
