//! The composite stage against its CPU reference (≤ 1 LSB), and the bytes it must keep: a
//! pixel neither shadowed nor covered is the camera's own byte.

mod common;

use arlight::cpu;
use arlight::stages::composite::Composite;
use common::{read_back, upload};

/// A small deterministic generator (xorshift32).
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> u32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        self.0
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 8) as f32 / (1u32 << 24) as f32
    }
}

fn channels(c: u32) -> [i32; 4] {
    [0, 8, 16, 24].map(|s| ((c >> s) & 0xff) as i32)
}

#[test]
fn composite_matches_cpu_reference_and_keeps_untouched_bytes() {
    let ctx = common::context();
    let (w, h) = (83u32, 61u32);
    let n = (w * h) as usize;
    let mut rng = Rng(0x1234_5678);
    let camera: Vec<u32> = (0..n).map(|_| rng.next() | 0xff00_0000).collect();
    // A quarter of the pixels unshadowed and uncovered, the rest mixed.
    let mut factor = Vec::with_capacity(n);
    let mut layer = Vec::with_capacity(n);
    for i in 0..n {
        let (f, l) = match i % 4 {
            0 => (1.0, [0.0; 4]),
            1 => (0.35 + 0.65 * rng.unit(), [0.0; 4]),
            2 => {
                let a = rng.unit();
                (1.0, [a * rng.unit(), a * rng.unit(), a * rng.unit(), a])
            }
            _ => (rng.unit(), [rng.unit(), rng.unit(), rng.unit(), 1.0]),
        };
        factor.push(f);
        layer.push(l);
    }
    let composite = Composite::new(&ctx, w, h).unwrap();
    let (cu, cd) = upload(&ctx, &camera);
    let (fu, fd) = upload(&ctx, &factor);
    let (lu, ld) = upload(&ctx, &layer);
    ctx.submit(None, |rec| {
        rec.copy(&cu, &cd);
        rec.copy(&fu, &fd);
        rec.copy(&lu, &ld);
        composite.record(rec, &cd, &fd, &ld);
        Ok(())
    })
    .unwrap();
    let background = read_back(&ctx, &composite.background);
    let image = read_back(&ctx, &composite.image);
    let (cpu_background, cpu_image) = cpu::composite::composite(&camera, &factor, &layer);
    let mut worst = 0;
    for i in 0..n {
        for (gpu, cpu) in [(background[i], cpu_background[i]), (image[i], cpu_image[i])] {
            let (g, c) = (channels(gpu), channels(cpu));
            worst = (0..4).map(|k| (g[k] - c[k]).abs()).fold(worst, i32::max);
        }
        if factor[i] == 1.0 && layer[i][3] == 0.0 {
            assert_eq!(image[i], camera[i], "pixel {i}: not the camera's byte");
            assert_eq!(background[i], camera[i], "pixel {i}: background");
        }
        if layer[i][3] == 0.0 {
            assert_eq!(image[i], background[i], "pixel {i}: uncovered but changed");
        }
    }
    assert!(worst <= 1, "GPU and CPU composites differ by {worst} LSB");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn composite_darkens_and_covers_in_linear_light() {
    // From the sRGB transfer (IEC 61966-2-1), not from the code: byte 188 is linear 0.5029;
    // half of it, 0.2514, is byte 137. Linear 0.5 is byte 188.
    let (background, image) = cpu::composite::composite_pixel(0xff00_00bc, 0.5, [0.0; 4]);
    assert_eq!(background & 0xff, 137);
    assert_eq!(image, background);
    // Full coverage by a premultiplied linear 0.5 grey: byte 188 whatever is behind.
    let (_, image) = cpu::composite::composite_pixel(0xff12_3456, 0.35, [0.5, 0.5, 0.5, 1.0]);
    assert_eq!(channels(image)[..3], [188, 188, 188]);
    // Half coverage of linear 0 over an unshadowed linear 0.5029: 0.2514, byte 137.
    let (_, image) = cpu::composite::composite_pixel(0xff00_00bc, 1.0, [0.0, 0.0, 0.0, 0.5]);
    assert_eq!(image & 0xff, 137);
}
