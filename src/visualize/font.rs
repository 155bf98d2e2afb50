//! Captions in a small embedded bitmap font (the public-domain 8 x 8 font
//! of the `font8x8` crate, drawn at a whole-number scale): no system fonts.

use font8x8::{BASIC_FONTS, UnicodeFonts};

use crate::image_io::RgbImage;

/// Pixels per glyph side at scale 1.
pub const GLYPH: u32 = 8;

/// The width (px) of `text` drawn at `scale`.
pub fn text_width(text: &str, scale: u32) -> u32 {
    text.chars().count() as u32 * GLYPH * scale
}

/// Draws `text` with its top-left corner at `(x, y)`, each font pixel a
/// `scale` x `scale` square of `colour`; characters the font lacks show as
/// `?`, and what falls outside the image is not drawn.
pub fn draw_text(image: &mut RgbImage, x: u32, y: u32, text: &str, scale: u32, colour: [u8; 3]) {
    for (i, c) in text.chars().enumerate() {
        let glyph = BASIC_FONTS
            .get(c)
            .or_else(|| BASIC_FONTS.get('?'))
            .unwrap_or([0; 8]);
        let left = x + i as u32 * GLYPH * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..GLYPH {
                if bits >> col & 1 == 0 {
                    continue;
                }
                fill_rect(
                    image,
                    left + col * scale,
                    y + row as u32 * scale,
                    scale,
                    scale,
                    colour,
                );
            }
        }
    }
}

/// Fills the rectangle at `(x, y)` of `width` x `height` pixels, clipped to the image.
pub fn fill_rect(image: &mut RgbImage, x: u32, y: u32, width: u32, height: u32, colour: [u8; 3]) {
    let x1 = (x + width).min(image.width);
    let y1 = (y + height).min(image.height);
    for py in y.min(y1)..y1 {
        let row = (py * image.width) as usize;
        for px in x.min(x1)..x1 {
            image.pixels[row + px as usize] = colour;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blank(width: u32, height: u32) -> RgbImage {
        RgbImage {
            width,
            height,
            pixels: vec![[0; 3]; (width * height) as usize],
        }
    }

    #[test]
    fn text_is_drawn_inside_its_box_and_clipped_at_the_border() {
        let mut image = blank(40, 20);
        draw_text(&mut image, 2, 2, "AB", 2, [255; 3]);
        let lit: Vec<(u32, u32)> = (0..20)
            .flat_map(|y| (0..40).map(move |x| (x, y)))
            .filter(|&(x, y)| image.pixels[(y * 40 + x) as usize] == [255; 3])
            .collect();
        assert!(!lit.is_empty());
        assert!(
            lit.iter()
                .all(|&(x, y)| (2..2 + text_width("AB", 2)).contains(&x) && (2..18).contains(&y))
        );
        // A glyph past the right border draws nothing there and does not panic.
        draw_text(&mut image, 36, 15, "W", 3, [9; 3]);
        assert!(image.pixels.contains(&[9; 3]));
    }
}
