//! PNG images as a modality: each image is one sample's stream of `height × width` pixels,
//! row-major, with one channel per colour component (`gray`, `r,g,b`, `r,g,b,a`, `gray,a`),
//! scaled to [0, 1] (8- and 16-bit depths; palettes and low bit depths are expanded).

use crate::dataset::{ImageShape, Signal};
use crate::error::{DataError, Result};
use std::path::Path;

/// One decoded image: its shape, channel names and pixels.
pub struct Image {
    /// Height × width.
    pub shape: ImageShape,
    /// One name per colour channel (`r`, `g`, `b`, or `gray`).
    pub channel_names: Vec<String>,
    /// Pixels in row-major order, one channel value per colour, scaled to 0…1.
    pub pixels: Signal,
}

/// Reads an 8-bit PNG (gray, RGB or RGBA; alpha dropped); errors name the file.
pub fn read_png(path: &Path) -> Result<Image> {
    let (file, _) = crate::io::open_regular(path, crate::io::max_input_bytes())?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let bad = |e: png::DecodingError| DataError::format(path, format!("not a readable PNG: {e}"));
    let mut reader = decoder.read_info().map_err(bad)?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(bad)?;
    let names: &[&str] = match info.color_type {
        png::ColorType::Grayscale => &["gray"],
        png::ColorType::GrayscaleAlpha => &["gray", "a"],
        png::ColorType::Rgb => &["r", "g", "b"],
        png::ColorType::Rgba => &["r", "g", "b", "a"],
        png::ColorType::Indexed => return Err(DataError::format(path, "palette PNG left unexpanded")),
    };
    let c = names.len();
    let (w, h) = (info.width as usize, info.height as usize);
    let bytes = &buf[..info.buffer_size()];
    let data: Vec<f32> = match info.bit_depth {
        png::BitDepth::Sixteen => bytes.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]]) as f32 / 65535.0).collect(),
        png::BitDepth::Eight => bytes.iter().map(|&b| b as f32 / 255.0).collect(),
        other => return Err(DataError::format(path, format!("bit depth {other:?} left unexpanded"))),
    };
    if data.len() != w * h * c || w == 0 || h == 0 {
        return Err(DataError::format(path, format!("{w}×{h} image with {c} channels decoded to {} values", data.len())));
    }
    Ok(Image {
        shape: ImageShape { height: h, width: w },
        channel_names: names.iter().map(|s| s.to_string()).collect(),
        pixels: Signal::new(data, c),
    })
}

/// Reads every path of `files` (relative to `base`); all must share size and colour type.
pub fn read_all(base: &Path, files: &[String], modality: &str) -> Result<(ImageShape, Vec<String>, Vec<Signal>)> {
    let mut first: Option<(ImageShape, Vec<String>, String)> = None;
    let mut out = Vec::with_capacity(files.len());
    for f in files {
        let p = base.join(f);
        let img = read_png(&p)?;
        match &first {
            None => first = Some((img.shape, img.channel_names.clone(), f.clone())),
            Some((shape, names, which)) => {
                if img.shape != *shape || img.channel_names != *names {
                    return Err(DataError::format(
                        &p,
                        format!(
                            "image modality `{modality}`: {}×{} {}, but {which} is {}×{} {} (every image of a modality must match)",
                            img.shape.width,
                            img.shape.height,
                            img.channel_names.join(","),
                            shape.width,
                            shape.height,
                            names.join(",")
                        ),
                    ));
                }
            }
        }
        out.push(img.pixels);
    }
    let (shape, names, _) = first.ok_or_else(|| DataError::invalid(format!("image modality `{modality}` lists no files")))?;
    Ok((shape, names, out))
}

/// Writes 8-bit pixels (`[h * w * c]`, c = 1, 3 or 4) as a PNG, atomically.
pub fn write_png(path: &Path, width: usize, height: usize, channels: usize, pixels: &[u8]) -> Result<()> {
    let color = match channels {
        1 => png::ColorType::Grayscale,
        3 => png::ColorType::Rgb,
        4 => png::ColorType::Rgba,
        c => return Err(DataError::invalid(format!("{c} channels: a PNG holds 1, 3 or 4"))),
    };
    crate::io::with_temp_then_rename(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| DataError::io(tmp, e))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        let err = |e: png::EncodingError| DataError::format(tmp, format!("writing PNG: {e}"));
        let mut w = enc.write_header().map_err(err)?;
        w.write_image_data(pixels).map_err(err)?;
        w.finish().map_err(err)
    })
}
