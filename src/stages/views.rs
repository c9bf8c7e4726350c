//! Stage 11, `views` (paper §4.3; DESIGN.md, Views): n views centred on the camera, view i
//! moved by (i - (n - 1) / 2) * baseline along the camera's own x with the same orientation
//! and intrinsics. The mesh of the accumulated depth (a vertex per valid pixel, no triangle
//! with a missing vertex or across a jump) coloured by the shadowed background is built once
//! (`glsl/views_mesh.comp`), rasterised row by row into each view with a depth test, and its
//! holes are filled from the background side (`glsl/views_raster.comp`); then the views are
//! laid out (`glsl/views_layout.comp`). Every buffer is made once: memory stays constant over a
//! run. The views' colours carry the background's 24 colour bits with alpha 255.
//!
//! **Objects per eye.** [`Views::record_with`] calls its `per_view` argument once per view,
//! after that view's mesh is rasterised and filled and before the layout, inside the `views`
//! scope: there the objects are rendered from [`ViewTarget::pose`] against
//! [`ViewTarget::depth`] into a layer, returned with the box it may cover
//! ([`objects_bounds`]); the stage puts it over the view and its layout pixels within that box
//! (`glsl/views_over.comp`, the composite's `over`). [`Views::record`] renders nothing there.
//!
//! **Cost** (lavapipe, 640x480): the mesh is built once for all views; side-by-side, per-view
//! and top-bottom layouts are written by the raster itself (no layout pass); the objects'
//! layer goes over only inside their bounds, and a view without an object in sight renders
//! none. Measured with sub-scopes (2 views, the synthetic room's 40 frames, load ~9 on 2
//! cores; bilateral ~11 ms there): before, mesh 10, raster 27, objects and the composite per
//! view 17 (also with no object in sight), layout passes 19 ms; after, the layout and the
//! empty objects' passes are gone. Alternating with the earlier stage (same load): 0.51 to
//! 0.69 of its median `views` ms (2 and 5 views). The rasters run one after the other (each
//! writes its place in the layout); run in parallel (no layout writes) they were ~8 % faster.
//!
//! With one view (`views.count = 1`) the stage does nothing: [`Views::active`] is false and the
//! layouts show the composite.

use std::sync::Arc;

use glam::{DMat4, DVec3};

use crate::abi::scene::SceneObject;
use crate::abi::views::{
    layout_code, layout_size, raster_lays_out, view_offset, view_shift, ViewsPush,
};
use crate::camera::Intrinsics;
use crate::config::{Layout, ViewsConfig};
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;
use crate::stages::objects::screen_bounds;

crate::push_constants!(ViewsPush {
    width,
    height,
    shift,
    jump,
    view,
    count,
    arrangement,
    subpixel,
    slant,
    origin,
    end
});

/// One view as the per-view seam of [`Views::record_with`] sees it.
pub struct ViewTarget<'a> {
    /// The view's index, 0 leftmost.
    pub index: usize,
    /// Its offset along the camera's x, metres.
    pub offset: f64,
    /// Its camera in the current camera's frame: a translation by `offset` along x (the view
    /// camera -> current camera transform; the world pose is `T_wc * pose`).
    pub pose: DMat4,
    /// Its depth (m, 0 = no surface), the view's `width` x `height` pixels, row-major.
    pub depth: &'a Buffer<f32>,
    /// Its colour, packed sRGB8 as the source stage's (RGBA8, r in the low byte).
    pub colour: &'a Buffer<u32>,
}

/// What the per-view seam of [`Views::record_with`] returns where it rendered objects: their
/// layer (premultiplied linear colour and coverage per pixel, the view's size, with texels)
/// and the pixel box [x0, y0, x1, y1) outside which it is empty ([`objects_bounds`]).
pub struct ViewObjects<'a> {
    pub layer: &'a Buffer<[f32; 4]>,
    pub bounds: [u32; 4],
}

/// The pixel box [x0, y0, x1, y1) of a `width` x `height` view from camera `t_wc` (camera ->
/// world) with intrinsics `k` that holds every pixel `objects` may draw (the union of their
/// screen bounds, the boxes its kernel is dispatched over); None when none is in sight.
pub fn objects_bounds(
    objects: &[SceneObject],
    t_wc: &DMat4,
    k: &Intrinsics,
    width: u32,
    height: u32,
) -> Option<[u32; 4]> {
    objects
        .iter()
        .filter_map(|o| {
            let c = DVec3::new(o.centre[0] as f64, o.centre[1] as f64, o.centre[2] as f64);
            screen_bounds(c, o.colour[3] as f64, t_wc, k, width, height)
        })
        .reduce(|a, b| {
            [
                a[0].min(b[0]),
                a[1].min(b[1]),
                a[2].max(b[2]),
                a[3].max(b[3]),
            ]
        })
}

/// The views stage: its kernels, each view's images and the layout image.
pub struct Views {
    mesh_kernel: Kernel,
    raster: Kernel,
    /// The objects' layer over a view and its layout pixels (`views_over.comp`).
    over: Kernel,
    /// Per source pixel, what the row walk needs: (z, 1 / z, colour, flags) (`views_mesh.comp`).
    mesh: Buffer<[f32; 4]>,
    layout_kernel: Kernel,
    cfg: ViewsConfig,
    width: u32,
    height: u32,
    /// Each view's depth in that view's camera (m), `width` x `height`, row-major: the mesh's
    /// nearest surface, a filled hole's the depth it was filled from, 0 where a whole row had
    /// no surface. Empty with one view.
    pub depth: Vec<Buffer<f32>>,
    /// Each view's colour, packed sRGB8 (RGBA8, r in the low byte), `width` x `height`.
    pub colour: Vec<Buffer<u32>>,
    /// The layout image (`layout_size()` pixels, packed sRGB8); `per-view` lays out
    /// side-by-side (what a presenter shows).
    pub layout: Buffer<u32>,
    /// Per view, the view as the raster draws it: (depth, colour, -, -) per pixel.
    drawn: Vec<Buffer<[f32; 4]>>,
    /// Per view, the filled pixels of each row (read by [`Views::hole_share`]).
    holes: Vec<Buffer<u32>>,
    /// Readback twins of the layout and of each view's colour ([`Views::record_readback`]).
    layout_read: Buffer<u32>,
    colour_read: Vec<Buffer<u32>>,
}

impl Views {
    /// The kernels and buffers for `cfg.count` views of `width` x `height` (the camera's).
    pub fn new(ctx: &Arc<Context>, cfg: &ViewsConfig, width: u32, height: u32) -> Result<Self> {
        let n = (width * height) as usize;
        let views = if cfg.count > 1 { cfg.count as usize } else { 0 };
        let (lw, lh) = layout_size(cfg.layout, cfg.count, width, height);
        let layout_len = if views > 0 { (lw * lh) as usize } else { 1 };
        let (t, b) = (Binding::Texels, Binding::Buffer);
        let each = |what: &str, i: usize| format!("views.{what}.{i}");
        let mut depth = Vec::with_capacity(views);
        let mut colour = Vec::with_capacity(views);
        let mut holes = Vec::with_capacity(views);
        let mut drawn = Vec::with_capacity(views);
        let mut colour_read = Vec::new();
        for i in 0..views {
            depth.push(Buffer::new(ctx, &each("depth", i), n, Memory::Device)?.with_texels()?);
            colour.push(Buffer::new(ctx, &each("colour", i), n, Memory::Device)?.with_texels()?);
            drawn.push(Buffer::new(ctx, &each("drawn", i), n, Memory::Device)?.with_texels()?);
            holes.push(Buffer::new(
                ctx,
                &each("holes", i),
                height as usize,
                Memory::Readback,
            )?);
            if cfg.layout == Layout::PerView {
                colour_read.push(Buffer::new(ctx, &each("read", i), n, Memory::Readback)?);
            }
        }
        let layout_read_len = if cfg.layout == Layout::PerView {
            1
        } else {
            layout_len
        };
        Ok(Views {
            raster: Kernel::new(
                ctx,
                "views_raster",
                spirv!("views_raster"),
                &[t, t, b, b, b, b],
                Push::of::<ViewsPush>(),
                &[],
            )?,
            over: Kernel::new(
                ctx,
                "views_over",
                spirv!("views_over"),
                &[t, b, b],
                Push::of::<ViewsPush>(),
                &[],
            )?,
            mesh_kernel: Kernel::new(
                ctx,
                "views_mesh",
                spirv!("views_mesh"),
                &[t, t, b],
                Push::of::<ViewsPush>(),
                &[],
            )?,
            mesh: Buffer::new(ctx, "views.mesh", n, Memory::Device)?.with_texels()?,
            layout_kernel: Kernel::new(
                ctx,
                "views_layout",
                spirv!("views_layout"),
                &[t, b],
                Push::of::<ViewsPush>(),
                &[],
            )?,
            cfg: cfg.clone(),
            width,
            height,
            depth,
            colour,
            layout: Buffer::new(ctx, "views.layout", layout_len, Memory::Device)?.with_texels()?,
            holes,
            drawn,
            layout_read: Buffer::new(ctx, "views.layout.read", layout_read_len, Memory::Readback)?,
            colour_read,
        })
    }

    /// Whether the stage runs (more than one view).
    pub fn active(&self) -> bool {
        !self.depth.is_empty()
    }

    /// The number of views.
    pub fn count(&self) -> u32 {
        self.cfg.count
    }

    /// The views' configuration.
    pub fn config(&self) -> &ViewsConfig {
        &self.cfg
    }

    /// View `i`'s offset along the camera's own x, metres.
    pub fn offset(&self, i: usize) -> f64 {
        view_offset(i as u32, self.cfg.count, self.cfg.baseline as f64)
    }

    /// View `i`'s camera -> current camera transform (a translation along x).
    pub fn view_from_camera(&self, i: usize) -> DMat4 {
        DMat4::from_translation(DVec3::new(self.offset(i), 0.0, 0.0))
    }

    /// The layout image's width and height in pixels (`per-view`: the side-by-side's).
    pub fn layout_size(&self) -> (u32, u32) {
        layout_size(self.cfg.layout, self.cfg.count, self.width, self.height)
    }

    fn push(&self, i: usize, k: &Intrinsics) -> ViewsPush {
        ViewsPush {
            width: self.width,
            height: self.height,
            shift: view_shift(k.fx, self.offset(i)),
            jump: self.cfg.jump,
            view: i as u32,
            count: self.cfg.count,
            arrangement: layout_code(self.cfg.layout),
            subpixel: self.cfg.subpixel as u32,
            slant: self.cfg.slant,
            origin: 0,
            end: 0,
        }
    }

    /// Records the views without objects: [`Views::record_with`] with nothing per view.
    pub fn record(
        &self,
        rec: &mut Recorder,
        depth: &Buffer<f32>,
        background: &Buffer<u32>,
        k: &Intrinsics,
    ) {
        self.record_with(rec, depth, background, k, |_, _| None);
    }

    /// Records the stage under the `views` scope: each view from `depth` (the accumulated
    /// depth in the current camera, m, 0 = missing, with texels) and `background` (the
    /// shadowed camera image without objects, packed sRGB8, with texels), `k` the camera's
    /// intrinsics; then `per_view` for each view in order (the objects' seam, see the module
    /// doc), whose layer, where it returns one, goes over the view within its bounds; then the
    /// layout (side-by-side, per-view and top-bottom are written by the raster and the
    /// objects' pass themselves). Nothing with one view.
    pub fn record_with<'l>(
        &self,
        rec: &mut Recorder,
        depth: &Buffer<f32>,
        background: &Buffer<u32>,
        k: &Intrinsics,
        mut per_view: impl FnMut(&mut Recorder, &ViewTarget) -> Option<ViewObjects<'l>>,
    ) {
        if !self.active() {
            return;
        }
        let rows = [self.height.div_ceil(self.raster.local_size()[0]), 1, 1];
        let grid = self.layout_kernel.groups_for(self.width, self.height);
        rec.scope("views", |rec| {
            // The raster's depth test starts from 0 (no surface).
            rec.parallel(|rec| {
                for d in &self.drawn {
                    rec.fill(d, 0);
                }
                rec.dispatch(
                    &self.mesh_kernel,
                    &[&depth.texels(), &background.texels(), &self.mesh],
                    &self.push(0, k),
                    grid,
                );
            });
            // Each raster writes its view's place in the layout: one after the other.
            for i in 0..self.depth.len() {
                rec.dispatch(
                    &self.raster,
                    &[
                        &self.mesh.texels(),
                        &self.drawn[i].texels(),
                        &self.depth[i],
                        &self.colour[i],
                        &self.holes[i],
                        &self.layout,
                    ],
                    &self.push(i, k),
                    rows,
                );
            }
            for i in 0..self.depth.len() {
                let objects = per_view(
                    rec,
                    &ViewTarget {
                        index: i,
                        offset: self.offset(i),
                        pose: self.view_from_camera(i),
                        depth: &self.depth[i],
                        colour: &self.colour[i],
                    },
                );
                let Some(o) = objects else { continue };
                let (x0, y0) = (o.bounds[0].min(self.width), o.bounds[1].min(self.height));
                let (x1, y1) = (o.bounds[2].min(self.width), o.bounds[3].min(self.height));
                if x0 >= x1 || y0 >= y1 {
                    continue;
                }
                let push = ViewsPush {
                    origin: x0 | y0 << 16,
                    end: x1 | y1 << 16,
                    ..self.push(i, k)
                };
                rec.dispatch(
                    &self.over,
                    &[&o.layer.texels(), &self.colour[i], &self.layout],
                    &push,
                    self.over.groups_for(x1 - x0, y1 - y0),
                );
            }
            if !raster_lays_out(self.cfg.layout) {
                for i in 0..self.colour.len() {
                    rec.dispatch(
                        &self.layout_kernel,
                        &[&self.colour[i].texels(), &self.layout],
                        &self.push(i, k),
                        grid,
                    );
                }
            }
        });
    }

    /// Records the copies that [`Views::read_layout`] and [`Views::read_views`] read after
    /// the submit: the layout, or with `per-view` each view's colour.
    pub fn record_readback(&self, rec: &mut Recorder) {
        if !self.active() {
            return;
        }
        if self.cfg.layout == Layout::PerView {
            for (c, r) in self.colour.iter().zip(&self.colour_read) {
                rec.copy(c, r);
            }
        } else {
            rec.copy(&self.layout, &self.layout_read);
        }
    }

    /// The layout image read back (after a submit with [`Views::record_readback`] completed;
    /// not for `per-view`): `layout_size()` pixels, packed sRGB8.
    pub fn read_layout(&self) -> Result<&[u32]> {
        self.layout_read.read()
    }

    /// Each view's colour read back (`per-view` only, after [`Views::record_readback`]).
    pub fn read_views(&self) -> Result<Vec<&[u32]>> {
        self.colour_read.iter().map(|b| b.read()).collect()
    }

    /// The last frame's mean share of filled (hole) pixels per view, 0..1 (after its submit
    /// completed); 0 with one view. report.json's `views.hole_share` is its mean over the
    /// processed frames.
    pub fn hole_share(&self) -> Result<f64> {
        if !self.active() {
            return Ok(0.0);
        }
        let mut filled = 0u64;
        for h in &self.holes {
            filled += h.read()?.iter().map(|&v| v as u64).sum::<u64>();
        }
        Ok(filled as f64 / (self.holes.len() as f64 * self.width as f64 * self.height as f64))
    }
}
