//! Images of datasets: 16-bit depth (PNG, or TIFF), 8-bit masks, RGB and
//! grey images (PNG, JPEG, TIFF), read (PNG written) and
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

/// The most bytes one decoded image may take (64 megapixels at 16 bits):
/// the image's header is checked against it before anything is allocated.
pub const MAX_DECODED_BYTES: u64 = 128 * 1024 * 1024;

/// Decodes an image file, checking its size from the header first: it must
/// be `size` when given, and decode to at most [`MAX_DECODED_BYTES`], so a
/// small file whose header claims a huge image allocates nothing.
fn decode(path: &Path, size: Option<(u32, u32)>) -> Result<DynamicImage> {
    let bytes = read_file(path)?;
    let reader = || {
        ImageReader::new(Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(|e| Error::read(path, e))
    };
    let cannot = |e: image::ImageError| Error::data(path, format!("cannot decode image: {e}"));
    let (width, height) = reader()?.into_dimensions().map_err(cannot)?;
    if let Some((w, h)) = size
        && (width, height) != (w, h)
    {
        return Err(Error::data(
            path,
            format!("image is {width} x {height} but the camera is {w} x {h}"),
        ));
    }
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_DECODED_BYTES);
    let mut reader = reader()?;
    reader.limits(limits);
    reader.decode().map_err(cannot)
}

/// Reads a 16-bit depth image (PNG, or TIFF as ITODD's) as millimetres (`value * depth_scale`; 0 where
/// there is no depth). `size` is the expected `(width, height)`.
pub fn read_depth_image(
    path: &Path,
    depth_scale: f64,
    size: Option<(u32, u32)>,
) -> Result<Vec<f32>> {
    let image = decode(path, size)?;
    let DynamicImage::ImageLuma16(buffer) = image else {
        return Err(Error::data(
            path,
            format!(
                "depth image is {:?}, expected a 16-bit single-channel PNG or TIFF",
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
    let image = decode(path, size)?;
    Ok(image
        .to_luma8()
        .into_raw()
        .into_iter()
        .map(|v| v > 0)
        .collect())
}

/// Reads a segmentation label of DenseFusion's `segnet_results`: an 8-bit
/// grey PNG whose pixels equal to 255 are the object (as DenseFusion's
/// `datasets/linemod/dataset.py` reads it in `eval` mode, line 104).
pub fn read_segnet_label(path: &Path, size: Option<(u32, u32)>) -> Result<Vec<bool>> {
    match decode(path, size)? {
        DynamicImage::ImageLuma8(grey) => {
            Ok(grey.into_raw().into_iter().map(|v| v == 255).collect())
        }
        other => Err(Error::data(
            path,
            format!(
                "a segnet label must be an 8-bit grey PNG (255 = the object), not {:?}",
                other.color()
            ),
        )),
    }
}

/// Reads an RGB image (PNG or any format the `image` crate decodes).
pub fn read_rgb(path: &Path, size: Option<(u32, u32)>) -> Result<RgbImage> {
    let image = decode(path, size)?;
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

/// An 8-bit RGB image as PNG bytes, compressed for speed rather than size
/// (pictures written by the dozen, as `visualize` does); `name` names the
/// picture in errors.
pub fn rgb_png_bytes(name: &Path, image: &RgbImage) -> Result<Vec<u8>> {
    let raw = image.pixels.iter().flatten().copied().collect();
    let buffer = ImageBuffer::<Rgb<u8>, _>::from_raw(image.width, image.height, raw)
        .ok_or_else(|| size_error(name))?;
    let mut bytes = Vec::new();
    let encoder = PngEncoder::new_with_quality(&mut bytes, CompressionType::Fast, FilterType::Sub);
    DynamicImage::ImageRgb8(buffer)
        .write_with_encoder(encoder)
        .map_err(|e| Error::data(name, format!("cannot encode PNG: {e}")))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// What the fuzzer found (fuzz/regressions/png; fuzz builds skip the
    /// PNG checksums, so here with them right): a PNG of a few bytes whose
    /// header claims a 16-bit grey image of 8 x 33,554,432 (512 MiB decoded).
    fn huge_header() -> tempfile::TempPath {
        let chunk = |kind: &[u8], data: &[u8]| {
            let mut c = (data.len() as u32).to_be_bytes().to_vec();
            c.extend_from_slice(kind);
            c.extend_from_slice(data);
            let crc = crc32fast::hash(&c[4..]);
            c.extend_from_slice(&crc.to_be_bytes());
            c
        };
        let mut ihdr = 8u32.to_be_bytes().to_vec();
        ihdr.extend_from_slice(&33_554_432u32.to_be_bytes());
        ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        png.extend(chunk(b"IHDR", &ihdr));
        png.extend(chunk(
            b"IDAT",
            &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
        ));
        png.extend(chunk(b"IEND", &[]));
        let mut file = tempfile::NamedTempFile::new().unwrap();
        std::io::Write::write_all(&mut file, &png).unwrap();
        file.into_temp_path()
    }

    #[test]
    fn a_header_claiming_a_huge_image_is_refused_before_decoding() {
        let path = huge_header();
        let e = read_depth_image(&path, 1.0, None).unwrap_err().to_string();
        assert!(
            e.contains("cannot decode image") && e.contains("limit"),
            "{e}"
        );
        let e = read_depth_image(&path, 1.0, Some((640, 480)))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("image is 8 x 33554432 but the camera is 640 x 480"),
            "{e}"
        );
        let e = read_mask_png(&path, Some((640, 480)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("but the camera is 640 x 480"), "{e}");
    }

    #[test]
    fn images_of_the_camera_size_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        write_png_u16(&path, 4, 3, (0..12).collect()).unwrap();
        assert_eq!(read_depth_image(&path, 0.5, Some((4, 3))).unwrap()[11], 5.5);
        let e = read_depth_image(&path, 0.5, Some((3, 4)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("image is 4 x 3 but the camera is 3 x 4"), "{e}");
    }

    #[test]
    fn segnet_labels_are_the_pixels_equal_to_255_of_an_8_bit_grey_png() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0000_label.png");
        let grey = image::GrayImage::from_raw(3, 1, vec![255, 254, 0]).unwrap();
        grey.save(&path).unwrap();
        assert_eq!(
            read_segnet_label(&path, Some((3, 1))).unwrap(),
            [true, false, false]
        );
        let colour = image::RgbImage::from_raw(3, 1, vec![255; 9]).unwrap();
        colour.save(&path).unwrap();
        let e = read_segnet_label(&path, None).unwrap_err().to_string();
        assert!(
            e.contains("0000_label.png") && e.contains("must be an 8-bit grey PNG"),
            "{e}"
        );
    }
}
