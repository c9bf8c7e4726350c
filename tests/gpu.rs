//! The GPU layer: kernels are checked against their SPIR-V, buffers and images round-trip.

mod common;

use arlight::gpu::{Binding, Buffer, Image, Kernel, Memory};

#[test]
fn kernel_interface_is_checked() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let push = std::mem::size_of::<arlight::stages::bilateral::BilateralPush>();
    assert!(Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Buffer, Binding::Buffer],
        push,
        &[]
    )
    .is_ok());
    let e = Kernel::new(&ctx, "bilateral", spv, &[Binding::Buffer], push, &[])
        .err()
        .expect("a missing binding is an error");
    assert!(e.to_string().contains("binding table"), "{e}");
    let e = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Buffer, Binding::Image],
        push,
        &[],
    )
    .err()
    .expect("a wrong type is an error");
    assert!(e.to_string().contains("binding table"), "{e}");
    let e = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Buffer, Binding::Buffer],
        push + 4,
        &[],
    )
    .err()
    .expect("a wrong push size is an error");
    assert!(e.to_string().contains("push constants"), "{e}");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn buffers_and_images_round_trip() {
    let ctx = common::context();
    let data: Vec<u32> = (0..1000).collect();
    let up = Buffer::from_slice(&ctx, "up", &data).unwrap();
    let dev = Buffer::<u32>::new(&ctx, "dev", 1000, Memory::Device).unwrap();
    let down = Buffer::<u32>::new(&ctx, "down", 1000, Memory::Readback).unwrap();
    let image = Image::new(&ctx, "img", 16, 8, ash::vk::Format::R32_UINT).unwrap();
    let from_image = Buffer::<u32>::new(&ctx, "from_image", 128, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&up, &dev);
        rec.copy(&dev, &down);
        rec.copy_image_to_buffer(&image, &from_image);
        Ok(())
    })
    .unwrap();
    assert_eq!(down.read().unwrap(), &data[..]);
    assert_eq!(from_image.read().unwrap().len(), 128);
    let filled = Buffer::<u32>::new(&ctx, "filled", 64, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.fill(&filled, 0xdead_beef);
        Ok(())
    })
    .unwrap();
    assert!(filled.read().unwrap().iter().all(|&v| v == 0xdead_beef));
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_wrong_dispatch_is_an_error_not_a_gpu_fault() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let push = arlight::stages::bilateral::BilateralPush {
        width: 16,
        height: 8,
        space_coeff: -0.1,
        range_coeff: -500.0,
        range_cutoff: 0.09,
    };
    let kernel = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Buffer, Binding::Buffer],
        std::mem::size_of_val(&push),
        &[],
    )
    .unwrap();
    let buffer = Buffer::<f32>::new(&ctx, "b", 128, Memory::Device).unwrap();
    let image = Image::new(&ctx, "img", 16, 8, ash::vk::Format::R32_SFLOAT).unwrap();
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer, &image], &push, [1, 1, 1]);
            Ok(())
        })
        .expect_err("an image where a buffer is expected");
    assert!(e.to_string().contains("dispatch of bilateral"), "{e}");
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer], &push, [1, 1, 1]);
            Ok(())
        })
        .expect_err("a missing binding");
    assert!(e.to_string().contains("1 bindings"), "{e}");
    common::assert_no_validation_messages(&ctx);
}
