//! SVG pictures to PNG and animated GIF, in pure Rust: `resvg` (with `tiny-skia`) rasterises,
//! `png` (through tiny-skia) and `gif` encode. Text is drawn with the system's fonts (fontdb);
//! the generic `sans-serif` family maps to the first of DejaVu Sans, Liberation Sans, Arial or
//! any installed face, so pictures read the same on a machine without Arial. Without any font
//! the text is left out and the shapes are still drawn.

use anyhow::{Context, Result};
use resvg::tiny_skia;
use resvg::usvg;

/// Sans-serif families tried, in order, for SVG's generic `sans-serif`.
const SANS: &[&str] = &["DejaVu Sans", "Liberation Sans", "Arial", "Helvetica"];

/// Rasterises SVG text; its fonts are loaded once, on the first picture with text.
pub struct Rasteriser {
    fonts: usvg::FontdbResolver,
    options: usvg::Options,
}

impl Default for Rasteriser {
    fn default() -> Self {
        Self::new()
    }
}

impl Rasteriser {
    /// A rasteriser with the system's fonts.
    pub fn new() -> Self {
        let fonts = usvg::FontdbResolver::new(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_system_fonts();
            let family = SANS
                .iter()
                .find(|f| {
                    db.faces()
                        .any(|face| face.families.iter().any(|(n, _)| n == *f))
                })
                .map(|f| f.to_string())
                .or_else(|| {
                    db.faces()
                        .next()
                        .and_then(|f| f.families.first())
                        .map(|f| f.0.clone())
                });
            if let Some(f) = family {
                db.set_sans_serif_family(f);
            }
            db
        });
        Self {
            fonts,
            options: usvg::Options::default(),
        }
    }

    /// The picture of `svg` as pixels (premultiplied RGBA, opaque where the picture is).
    pub fn pixmap(&self, svg: &str) -> Result<tiny_skia::Pixmap> {
        let resolvers = usvg::Resolvers {
            font: &self.fonts,
            ..Default::default()
        };
        let tree = usvg::Tree::from_str(svg, &self.options, &resolvers)
            .context("reading the SVG picture to rasterise")?;
        let size = tree.size().to_int_size();
        let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
            .context("the picture has no area")?;
        resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
        Ok(pixmap)
    }

    /// The picture of `svg` as a PNG file's bytes.
    pub fn png(&self, svg: &str) -> Result<Vec<u8>> {
        self.pixmap(svg)?.encode_png().context("encoding the PNG")
    }

    /// `pictures` (all of one size) as one animated GIF, each shown `frame_seconds` (GIF counts
    /// hundredths of a second: rounded, at least 0.02 s, which browsers honour), looping
    /// forever. Colours are quantised per frame (NeuQuant, `gif`'s encoder).
    pub fn gif(&self, pictures: &[String], frame_seconds: f64) -> Result<Vec<u8>> {
        let first = pictures.first().context("no frames to encode")?;
        let size = self.pixmap(first)?;
        let (w, h) = (size.width(), size.height());
        let (w16, h16) = (
            u16::try_from(w).context("the picture is too wide for a GIF")?,
            u16::try_from(h).context("the picture is too tall for a GIF")?,
        );
        let delay = ((frame_seconds * 100.0).round() as u16).max(2);
        let mut bytes = Vec::new();
        {
            let mut enc =
                gif::Encoder::new(&mut bytes, w16, h16, &[]).context("starting the GIF")?;
            enc.set_repeat(gif::Repeat::Infinite)
                .context("setting the GIF to loop")?;
            for (k, svg) in pictures.iter().enumerate() {
                let pm = self.pixmap(svg)?;
                anyhow::ensure!(
                    pm.width() == w && pm.height() == h,
                    "frame {k} is {}x{}, the first is {w}x{h}: a GIF's frames share one size",
                    pm.width(),
                    pm.height()
                );
                let mut rgba = demultiply(pm.data());
                let mut frame = gif::Frame::from_rgba_speed(w16, h16, &mut rgba, 10);
                frame.delay = delay;
                enc.write_frame(&frame).context("writing a GIF frame")?;
            }
        }
        Ok(bytes)
    }
}

/// Straight RGBA from tiny-skia's premultiplied pixels.
fn demultiply(data: &[u8]) -> Vec<u8> {
    data.chunks_exact(4)
        .flat_map(|p| {
            let a = p[3];
            if a == 0 || a == 255 {
                [p[0], p[1], p[2], a]
            } else {
                let un = |c: u8| ((c as u16 * 255 + a as u16 / 2) / a as u16).min(255) as u8;
                [un(p[0]), un(p[1]), un(p[2]), a]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SVG: &str = r##"<svg xmlns="http://www.w3.org/2000/svg" width="40" height="20" viewBox="0 0 40 20"><rect width="40" height="20" fill="#ffffff"/><rect x="0" y="0" width="10" height="10" fill="#0072B2"/></svg>"##;

    #[test]
    fn a_picture_becomes_pixels_where_the_svg_draws_them() {
        let pm = Rasteriser::new().pixmap(SVG).unwrap();
        assert_eq!((pm.width(), pm.height()), (40, 20));
        let px = |x: u32, y: u32| {
            let c = pm.pixel(x, y).unwrap();
            (c.red(), c.green(), c.blue())
        };
        assert_eq!(px(5, 5), (0x00, 0x72, 0xB2));
        assert_eq!(px(30, 15), (255, 255, 255));
    }

    #[test]
    fn png_and_gif_bytes_are_those_formats() {
        let r = Rasteriser::new();
        let png = r.png(SVG).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let gif = r.gif(&[SVG.to_string(), SVG.to_string()], 0.1).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");
        let mut dec = gif::DecodeOptions::new().read_info(gif.as_slice()).unwrap();
        let mut n = 0;
        while let Some(f) = dec.read_next_frame().unwrap() {
            assert_eq!(f.delay, 10);
            n += 1;
        }
        assert_eq!(n, 2);
        let other = SVG
            .replace("width=\"40\"", "width=\"41\"")
            .replace("0 0 40 20", "0 0 41 20");
        assert!(r.gif(&[SVG.to_string(), other], 0.1).is_err());
    }

    #[test]
    fn premultiplied_pixels_are_demultiplied() {
        assert_eq!(demultiply(&[64, 0, 0, 128]), vec![128, 0, 0, 128]);
        assert_eq!(
            demultiply(&[1, 2, 3, 255, 0, 0, 0, 0]),
            vec![1, 2, 3, 255, 0, 0, 0, 0]
        );
    }
}
