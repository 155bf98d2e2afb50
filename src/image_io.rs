//! PNG images of datasets: 16-bit depth, 8-bit masks and RGB, read and
//! written through the `image` crate, with errors that name the file and
//! what is wrong with it.

use std::io::Cursor;
use std::path::Path;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{DynamicImage, ImageBuffer, ImageReader, Luma, Rgb};

use crate::error::{Error, Result, read_file};

/// An RGB image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels, row-major.
    pub pixels: Vec<[u8; 3]>,
}

fn decode(path: &Path) -> Result<DynamicImage> {
    let bytes = read_file(path)?;
    ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::read(path, e))?
        .decode()
        .map_err(|e| Error::data(path, format!("cannot decode image: {e}")))
}

fn check_size(path: &Path, image: &DynamicImage, size: Option<(u32, u32)>) -> Result<()> {
    match size {
        Some((w, h)) if (image.width(), image.height()) != (w, h) => Err(Error::data(
            path,
            format!(
                "image is {} x {} but the camera is {w} x {h}",
                image.width(),
                image.height()
            ),
        )),
        _ => Ok(()),
    }
}

/// Reads a 16-bit depth PNG as millimetres (`value * depth_scale`; 0 where
/// there is no depth). `size` is the expected `(width, height)`.
pub fn read_depth_png(path: &Path, depth_scale: f64, size: Option<(u32, u32)>) -> Result<Vec<f32>> {
    let image = decode(path)?;
    check_size(path, &image, size)?;
    let DynamicImage::ImageLuma16(buffer) = image else {
        return Err(Error::data(
            path,
            format!(
                "depth image is {:?}, expected a 16-bit single-channel PNG",
                image.color()
            ),
        ));
    };
    Ok(buffer
        .into_raw()
        .into_iter()
        .map(|d| (f64::from(d) * depth_scale) as f32)
        .collect())
}

/// Reads a mask PNG (any non-zero pixel is in the mask; 8- or 16-bit, grey
/// or colour).
pub fn read_mask_png(path: &Path, size: Option<(u32, u32)>) -> Result<Vec<bool>> {
    let image = decode(path)?;
    check_size(path, &image, size)?;
    Ok(image
        .to_luma8()
        .into_raw()
        .into_iter()
        .map(|v| v > 0)
        .collect())
}

/// Reads an RGB image (PNG or any format the `image` crate decodes).
pub fn read_rgb(path: &Path, size: Option<(u32, u32)>) -> Result<RgbImage> {
    let image = decode(path)?;
    check_size(path, &image, size)?;
    let (width, height) = (image.width(), image.height());
    let pixels = image
        .to_rgb8()
        .into_raw()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Ok(RgbImage {
        width,
        height,
        pixels,
    })
}

fn encode(path: &Path, image: DynamicImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let encoder =
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Default, FilterType::Adaptive);
    image
        .write_with_encoder(encoder)
        .map_err(|e| Error::data(path, format!("cannot encode PNG: {e}")))?;
    Ok(bytes)
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| Error::write(path, e))
}

fn size_error(path: &Path) -> Error {
    Error::data(path, "pixel buffer does not match the image size")
}

/// Writes a 16-bit single-channel PNG (BOP depth).
pub fn write_png_u16(path: &Path, width: u32, height: u32, pixels: Vec<u16>) -> Result<()> {
    let buffer = ImageBuffer::<Luma<u16>, _>::from_raw(width, height, pixels)
        .ok_or_else(|| size_error(path))?;
    write(path, &encode(path, DynamicImage::ImageLuma16(buffer))?)
}

/// Writes a mask as an 8-bit PNG, 255 inside and 0 outside (BOP masks).
pub fn write_mask_png(path: &Path, width: u32, height: u32, mask: &[bool]) -> Result<()> {
    let pixels = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    let buffer = ImageBuffer::<Luma<u8>, _>::from_raw(width, height, pixels)
        .ok_or_else(|| size_error(path))?;
    write(path, &encode(path, DynamicImage::ImageLuma8(buffer))?)
}

/// Writes an 8-bit RGB PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, pixels: &[[u8; 3]]) -> Result<()> {
    let raw = pixels.iter().flatten().copied().collect();
    let buffer =
        ImageBuffer::<Rgb<u8>, _>::from_raw(width, height, raw).ok_or_else(|| size_error(path))?;
    write(path, &encode(path, DynamicImage::ImageRgb8(buffer))?)
}
