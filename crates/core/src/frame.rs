//! The ground floor every stage stands on: a decoded camera frame and the region of interest in it.
//! Inputs (`io`, `sim`) produce [`Frame`]s, the image stage reads the [`Roi`] of one, and the calibration
//! maps ROI pixels to the laser plane.

use serde::{Deserialize, Serialize};

/// A decoded camera frame: 8-bit gray or 8-bit RGB, as the inputs allow (docs/formats.md).
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    Gray(::image::GrayImage),
    Rgb(::image::RgbImage),
}

impl Frame {
    pub fn width(&self) -> u32 {
        match self {
            Frame::Gray(g) => g.width(),
            Frame::Rgb(c) => c.width(),
        }
    }

    pub fn height(&self) -> u32 {
        match self {
            Frame::Gray(g) => g.height(),
            Frame::Rgb(c) => c.height(),
        }
    }

    /// Channels per pixel (1 or 3).
    pub fn channels(&self) -> usize {
        match self {
            Frame::Gray(_) => 1,
            Frame::Rgb(_) => 3,
        }
    }

    /// The raw interleaved bytes, row-major, `width * channels` bytes per row.
    pub fn as_bytes(&self) -> &[u8] {
        match self {
            Frame::Gray(g) => g.as_raw(),
            Frame::Rgb(c) => c.as_raw(),
        }
    }

    /// Converts any decoded image: 8-bit gray and RGB pass through, everything else is converted
    /// (alpha dropped, 16-bit scaled down), so the pipeline sees one of two layouts.
    pub fn from_dynamic(img: ::image::DynamicImage) -> Frame {
        use ::image::DynamicImage as D;
        match img {
            D::ImageLuma8(g) => Frame::Gray(g),
            D::ImageRgb8(c) => Frame::Rgb(c),
            D::ImageLuma16(_) | D::ImageLumaA8(_) | D::ImageLumaA16(_) => {
                Frame::Gray(img.to_luma8())
            }
            other => Frame::Rgb(other.to_rgb8()),
        }
    }
}

/// The region of interest in full-frame pixels (paper §III-A: "the ROI is artificially defined").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Roi {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Roi {
    /// The paper's ROI (§V: 850 × 500 in a 1280 × 720 frame), centred horizontally.
    pub const PAPER: Roi = Roi {
        x: 215,
        y: 150,
        width: 850,
        height: 500,
    };

    /// The whole of a `width × height` frame.
    pub fn full(width: u32, height: u32) -> Roi {
        Roi {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// Whether the ROI lies inside a `width × height` frame and is not empty.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.width > 0
            && self.height > 0
            && u64::from(self.x) + u64::from(self.width) <= u64::from(width)
            && u64::from(self.y) + u64::from(self.height) <= u64::from(height)
    }
}

impl std::fmt::Display for Roi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}+{}+{}", self.width, self.height, self.x, self.y)
    }
}
