//! Reference of stage 11, `views` (`glsl/views_raster.comp`, `glsl/views_layout.comp`): the
//! mesh of the depth rasterised row by row into a view moved along the camera's x, its holes
//! filled from the background side, and the layouts. The same steps in the same order as the
//! kernels, in f32.

use crate::abi::views::{layout_size, pack_srgb8, unpack_srgb8, MAX_DEPTH, MIN_DEPTH};
use crate::config::{Layout, ViewsConfig};

/// One synthesised view: depth (m, 0 = no surface) and packed sRGB8 colour, row-major, and
/// the number of pixels its hole filling wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub depth: Vec<f32>,
    pub colour: Vec<u32>,
    pub filled: u64,
}

/// Whether a mesh triangle with vertex depths `a`, `b`, `c` is kept: none missing (0) and
/// max - min <= `jump` * min.
pub fn kept(a: f32, b: f32, c: f32, jump: f32) -> bool {
    let lo = a.min(b.min(c));
    let hi = a.max(b.max(c));
    lo > 0.0 && hi - lo <= jump * lo
}

/// The depth of a mesh vertex: 0 when missing or outside [MIN_DEPTH, MAX_DEPTH].
pub fn vertex_depth(d: f32) -> f32 {
    if (MIN_DEPTH..=MAX_DEPTH).contains(&d) {
        d
    } else {
        0.0
    }
}

struct Row<'a> {
    depth: &'a mut [f32],
    colour: &'a mut [u32],
    w: i32,
}

impl Row<'_> {
    fn plot(&mut self, px: i32, z: f32, colour: u32) {
        let i = px as usize;
        let old = self.depth[i];
        if old == 0.0 || z < old {
            self.depth[i] = z;
            self.colour[i] = colour;
        }
    }

    /// The segment between two vertices of the row at depths `z0`, `z1` (inverses `iz0`,
    /// `iz1`) projected to `u0`, `u1`.
    #[allow(clippy::too_many_arguments)]
    fn segment(
        &mut self,
        u0: f32,
        u1: f32,
        z0: f32,
        z1: f32,
        iz0: f32,
        iz1: f32,
        c0: u32,
        c1: u32,
    ) {
        let lo = u0.min(u1).max(-1.0);
        let hi = u0.max(u1).min(self.w as f32);
        if lo > hi {
            return;
        }
        let p0 = (lo.ceil() as i32).max(0);
        let p1 = (hi.floor() as i32).min(self.w - 1);
        let (a, b) = (unpack_srgb8(c0), unpack_srgb8(c1));
        let du = u1 - u0;
        for px in p0..=p1 {
            let l = if du == 0.0 {
                if z0 <= z1 {
                    0.0
                } else {
                    1.0
                }
            } else {
                (px as f32 - u0) / du
            };
            let l = l.clamp(0.0, 1.0);
            let (z, c) = if l == 0.0 {
                (z0, c0)
            } else if l == 1.0 {
                (z1, c1)
            } else {
                let iz = (1.0 - l) * iz0 + l * iz1;
                let z = 1.0 / iz;
                let t = (l * iz1) * z;
                let m = [0, 1, 2].map(|k| a[k] * (1.0 - t) + b[k] * t);
                (z, pack_srgb8(m))
            };
            self.plot(px, z, c);
        }
    }
}

/// View synthesis for one view: the mesh of `depth` (m, 0 = missing), coloured by
/// `background` (packed sRGB8), seen from the camera moved along its x so that a point at
/// depth z moves by -`shift` * (1 / z) pixels (`shift` = fx * offset, as
/// [`crate::abi::views::view_shift`] gives it); triangles across a jump of more than `jump`
/// times their nearest depth are dropped; holes are filled from their row's farther neighbour.
pub fn view(depth: &[f32], background: &[u32], w: usize, h: usize, shift: f32, jump: f32) -> View {
    let n = w * h;
    // The views carry the colour's 24 bits; alpha is 255.
    let background: Vec<u32> = background.iter().map(|c| c | 0xff00_0000).collect();
    let background = background.as_slice();
    let mut out_depth = vec![0.0f32; n];
    let mut out_colour = vec![0u32; n];
    let (wi, hi) = (w as i32, h as i32);
    let at = |x: i32, y: i32| -> f32 {
        if x < 0 || y < 0 || x >= wi || y >= hi {
            0.0
        } else {
            vertex_depth(depth[(y * wi + x) as usize])
        }
    };
    let mut filled = 0u64;
    for y in 0..hi {
        let row = (y * wi) as usize;
        let mut r = Row {
            depth: &mut out_depth[row..row + w],
            colour: &mut out_colour[row..row + w],
            w: wi,
        };
        let (mut a0, mut c0, mut bm, mut b0) = (at(0, y - 1), at(0, y), 0.0, at(0, y + 1));
        let mut col0 = background[row];
        // A vertex at depth z projects to x - shift * (1 / z).
        let inv = |z: f32| if z > 0.0 { 1.0 / z } else { 0.0 };
        let mut iz0 = inv(c0);
        let mut u0 = 0.0 - shift * iz0;
        for x in 0..wi {
            let a1 = at(x + 1, y - 1);
            let c1 = at(x + 1, y);
            let col1 = if x + 1 < wi {
                background[row + x as usize + 1]
            } else {
                0
            };
            let iz1 = inv(c1);
            let u1 = (x + 1) as f32 - shift * iz1;
            if c0 > 0.0 {
                // Alone on the row in T1(x, y-1) or T2(x-1, y): a pixel only on its centre.
                if u0 == u0.floor()
                    && u0 >= 0.0
                    && u0 <= (wi - 1) as f32
                    && (kept(a0, a1, c0, jump) || kept(c0, b0, bm, jump))
                {
                    r.plot(u0 as i32, c0, col0);
                }
                // On the row's edge of T1(x, y) or T2(x, y-1).
                if c1 > 0.0 && (kept(c0, c1, b0, jump) || kept(a1, c1, c0, jump)) {
                    r.segment(u0, u1, c0, c1, iz0, iz1, col0, col1);
                }
            }
            a0 = a1;
            c0 = c1;
            bm = b0;
            b0 = at(x + 1, y + 1);
            col0 = col1;
            iz0 = iz1;
            u0 = u1;
        }
        filled += fill_row(r.depth, r.colour, &background[row..row + w]);
    }
    View {
        depth: out_depth,
        colour: out_colour,
        filled,
    }
}

/// Fills a row's holes (depth 0): each run takes the colour and depth of the farther of its
/// two neighbours (the one with the larger depth; the left one on a tie), or of its one
/// neighbour at the border; a row with nothing covered keeps `background` (depth 0). Returns
/// the pixels filled.
pub fn fill_row(depth: &mut [f32], colour: &mut [u32], background: &[u32]) -> u64 {
    let w = depth.len();
    let mut filled = 0;
    let mut x = 0;
    while x < w {
        if depth[x] > 0.0 {
            x += 1;
            continue;
        }
        let first = x;
        while x < w && depth[x] == 0.0 {
            x += 1;
        }
        let last = x - 1;
        let dl = if first > 0 { depth[first - 1] } else { 0.0 };
        let dr = if last + 1 < w { depth[last + 1] } else { 0.0 };
        filled += (last - first + 1) as u64;
        if dl > 0.0 || dr > 0.0 {
            let src = if dl >= dr { first - 1 } else { last + 1 };
            let (d, c) = (depth[src], colour[src]);
            depth[first..=last].fill(d);
            colour[first..=last].fill(c);
        } else {
            colour[first..=last].copy_from_slice(&background[first..=last]);
        }
    }
    filled
}

/// floor(slant y) mod n, in 0..n-1 (as `row_offset` in `glsl/views_layout.comp`).
fn row_offset(slant: f32, y: u32, n: u32) -> u32 {
    let b = (slant * y as f32).floor();
    let m = b - n as f32 * (b / n as f32).floor();
    m.clamp(0.0, (n - 1) as f32) as u32
}

/// The layout image of `views` (each `w` x `h`, packed sRGB8) as `cfg.layout` arranges them
/// (`per-view` as side-by-side), with its width and height.
pub fn layout(views: &[Vec<u32>], w: usize, h: usize, cfg: &ViewsConfig) -> (Vec<u32>, u32, u32) {
    let n = views.len() as u32;
    let (lw, lh) = layout_size(cfg.layout, n, w as u32, h as u32);
    let mut out = vec![0u32; (lw * lh) as usize];
    for y in 0..h {
        for x in 0..w {
            let o = y * w + x;
            match cfg.layout {
                Layout::SideBySide | Layout::PerView => {
                    for (i, v) in views.iter().enumerate() {
                        out[y * lw as usize + i * w + x] = v[o];
                    }
                }
                Layout::TopBottom => {
                    for (i, v) in views.iter().enumerate() {
                        out[(i * h + y) * w + x] = v[o];
                    }
                }
                Layout::Interleaved => {
                    let r = row_offset(cfg.slant, y as u32, n);
                    let mut c = 0xff00_0000u32;
                    for ch in 0..3u32 {
                        let v = if cfg.subpixel {
                            (3 * (x as u32 % n) + ch + r) % n
                        } else {
                            (x as u32 % n + r) % n
                        };
                        c |= views[v as usize][o] & (0xff << (8 * ch));
                    }
                    out[o] = c;
                }
                Layout::Anaglyph => {
                    out[o] = (views[0][o] & 0xff) | (views[1][o] & 0xffff00) | 0xff00_0000;
                }
            }
        }
    }
    (out, lw, lh)
}
