//! The Rust twin of `glsl/common/views.glsl`: the views' push constants, the layout codes, the
//! depth range of a mesh vertex, the sRGB8 packing and each view's offset.

use bytemuck::{Pod, Zeroable};

use crate::config::Layout;

/// Twin of `ViewsPush` in `glsl/common/views.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ViewsPush {
    /// Pixels of one view (the camera's).
    pub width: u32,
    pub height: u32,
    /// fx * s_i in pixel metres (clamped to +-[`MAX_SHIFT`]): a point at depth z moves by
    /// -shift / z pixels along x.
    pub shift: f32,
    /// A triangle is dropped when max - min > jump * min of its depths.
    pub jump: f32,
    /// This dispatch's view i.
    pub view: u32,
    /// n views.
    pub count: u32,
    /// `LAYOUT_*`.
    pub arrangement: u32,
    /// Interleaved: 1 = the view is chosen per colour sub-pixel.
    pub subpixel: u32,
    /// Interleaved: view offset per row.
    pub slant: f32,
    /// `views_over.comp`: the first pixel of its box, x | y << 16.
    pub origin: u32,
    /// `views_over.comp`: one past the box's last pixel, x | y << 16.
    pub end: u32,
}

pub const LAYOUT_SIDE_BY_SIDE: u32 = 0;
pub const LAYOUT_TOP_BOTTOM: u32 = 1;
pub const LAYOUT_INTERLEAVED: u32 = 2;
pub const LAYOUT_ANAGLYPH: u32 = 3;

/// The depths (m) a mesh vertex may have; others count as missing.
pub const MIN_DEPTH: f32 = 1e-6;
pub const MAX_DEPTH: f32 = 1e6;
/// The largest |shift| pushed, so that shift / z stays finite.
pub const MAX_SHIFT: f32 = 1e30;

/// Whether the raster writes the layout image itself (side-by-side, per-view, top-bottom), so
/// that no layout pass runs (`layout_index` in views.glsl).
pub fn raster_lays_out(layout: Layout) -> bool {
    matches!(layout_code(layout), LAYOUT_SIDE_BY_SIDE | LAYOUT_TOP_BOTTOM)
}

/// The kernel's code for `layout` (`per-view` lays out as side-by-side: the presenter shows it).
pub fn layout_code(layout: Layout) -> u32 {
    match layout {
        Layout::SideBySide | Layout::PerView => LAYOUT_SIDE_BY_SIDE,
        Layout::TopBottom => LAYOUT_TOP_BOTTOM,
        Layout::Interleaved => LAYOUT_INTERLEAVED,
        Layout::Anaglyph => LAYOUT_ANAGLYPH,
    }
}

/// The layout image's size in pixels for `n` views of `width` x `height`.
pub fn layout_size(layout: Layout, n: u32, width: u32, height: u32) -> (u32, u32) {
    match layout_code(layout) {
        LAYOUT_SIDE_BY_SIDE => (n * width, height),
        LAYOUT_TOP_BOTTOM => (width, n * height),
        _ => (width, height),
    }
}

/// View `i`'s offset of `n` along the camera's own x, metres: (i - (n - 1) / 2) * baseline
/// (DESIGN.md, Views: the views are centred on the camera; for odd n the middle one is it).
pub fn view_offset(i: u32, n: u32, baseline: f64) -> f64 {
    (i as f64 - (n as f64 - 1.0) / 2.0) * baseline
}

/// The pushed shift of a view `offset` metres along x, for focal length `fx` pixels.
pub fn view_shift(fx: f64, offset: f64) -> f32 {
    ((fx * offset) as f32).clamp(-MAX_SHIFT, MAX_SHIFT)
}

/// Twin of `unpack_srgb8_bytes`: a packed sRGB8 colour (RGBA8, r in the low byte) as 0..255 floats.
pub fn unpack_srgb8(c: u32) -> [f32; 3] {
    [
        (c & 0xff) as f32,
        ((c >> 8) & 0xff) as f32,
        ((c >> 16) & 0xff) as f32,
    ]
}

/// Twin of `pack_srgb8_bytes`: 0..255 floats, rounded half up, packed with alpha 255.
pub fn pack_srgb8(c: [f32; 3]) -> u32 {
    let q = |v: f32| (v + 0.5).floor().clamp(0.0, 255.0) as u32;
    q(c[0]) | q(c[1]) << 8 | q(c[2]) << 16 | 0xff00_0000
}
