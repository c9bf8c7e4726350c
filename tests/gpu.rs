//! The GPU layer: kernels are checked against their SPIR-V, buffers and images round-trip.

mod common;

use arlight::gpu::{Binding, Buffer, Image, Kernel, Memory};

#[test]
fn kernel_interface_is_checked() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let push = std::mem::size_of::<arlight::abi::bilateral::BilateralPush>();
    assert!(Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Texels, Binding::Buffer],
        push,
        &[]
    )
    .is_ok());
    let e = Kernel::new(&ctx, "bilateral", spv, &[Binding::Texels], push, &[])
        .err()
        .expect("a missing binding is an error");
    assert!(e.to_string().contains("binding table"), "{e}");
    let e = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Texels, Binding::Image],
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
        push,
        &[],
    )
    .err()
    .expect("a storage buffer where the shader reads a texel buffer is an error");
    assert!(e.to_string().contains("binding table"), "{e}");
    let e = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Texels, Binding::Buffer],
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
    // Each texel its own value, so that a transposed, strided or offset copy shows.
    let texels: Vec<u32> = (0..128).map(|i| 0x5a00_0000 | (i * 37)).collect();
    write_image_by_hand(
        &ctx,
        &Buffer::from_slice(&ctx, "to_image", &texels).unwrap(),
        &image,
    );
    let from_image = Buffer::<u32>::new(&ctx, "from_image", 128, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&up, &dev);
        rec.copy(&dev, &down);
        rec.copy_image_to_buffer(&image, &from_image);
        Ok(())
    })
    .unwrap();
    assert_eq!(down.read().unwrap(), &data[..]);
    assert_eq!(from_image.read().unwrap(), &texels[..]);
    let filled = Buffer::<u32>::new(&ctx, "filled", 64, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.fill(&filled, 0xdead_beef);
        Ok(())
    })
    .unwrap();
    assert!(filled.read().unwrap().iter().all(|&v| v == 0xdead_beef));
    common::assert_no_validation_messages(&ctx);
}

/// Copies `src` into `image` with a command buffer recorded by hand (the recorder has no
/// buffer-to-image copy yet), through TRANSFER_DST_OPTIMAL and back to GENERAL; waits for it.
fn write_image_by_hand(ctx: &arlight::gpu::Context, src: &Buffer<u32>, image: &Image) {
    use ash::vk;
    let d = &ctx.device;
    // SAFETY: every handle is created, used and destroyed here; the submit is waited for.
    unsafe {
        let pool = d
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family),
                None,
            )
            .unwrap();
        let cmd = d
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )
            .unwrap()[0];
        d.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        let region = [vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: image.width,
                height: image.height,
                depth: 1,
            })];
        type Use = (vk::PipelineStageFlags2, vk::AccessFlags2);
        let layout = |old, new, (src_stage, src_access): Use, (dst_stage, dst_access): Use| {
            let barrier = [vk::ImageMemoryBarrier2::default()
                .src_stage_mask(src_stage)
                .src_access_mask(src_access)
                .dst_stage_mask(dst_stage)
                .dst_access_mask(dst_access)
                .old_layout(old)
                .new_layout(new)
                .image(image.raw())
                .subresource_range(
                    vk::ImageSubresourceRange::default()
                        .aspect_mask(vk::ImageAspectFlags::COLOR)
                        .level_count(1)
                        .layer_count(1),
                )];
            d.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().image_memory_barriers(&barrier),
            );
        };
        let all = (
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::MEMORY_WRITE,
        );
        let copy = (
            vk::PipelineStageFlags2::COPY,
            vk::AccessFlags2::TRANSFER_WRITE,
        );
        let dst = vk::ImageLayout::TRANSFER_DST_OPTIMAL;
        layout(vk::ImageLayout::GENERAL, dst, all, copy);
        d.cmd_copy_buffer_to_image(cmd, src.raw(), image.raw(), dst, &region);
        layout(dst, vk::ImageLayout::GENERAL, copy, all);
        d.end_command_buffer(cmd).unwrap();
        let fence = d
            .create_fence(&vk::FenceCreateInfo::default(), None)
            .unwrap();
        let cmds = [cmd];
        d.queue_submit(
            ctx.queue,
            &[vk::SubmitInfo::default().command_buffers(&cmds)],
            fence,
        )
        .unwrap();
        d.wait_for_fences(&[fence], true, u64::MAX).unwrap();
        d.destroy_fence(fence, None);
        d.destroy_command_pool(pool, None);
    }
}

#[test]
fn a_wrong_dispatch_is_an_error_not_a_gpu_fault() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let push = arlight::abi::bilateral::BilateralPush {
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
        &[Binding::Texels, Binding::Buffer],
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
        .expect_err("a buffer where a texel buffer is expected");
    assert!(e.to_string().contains("dispatch of bilateral"), "{e}");
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer.texels(), &image], &push, [1, 1, 1]);
            Ok(())
        })
        .expect_err("an image where a buffer is expected");
    assert!(e.to_string().contains("dispatch of bilateral"), "{e}");
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer.texels(), &buffer], &push, [1, 1, 1]);
            Ok(())
        })
        .expect_err("a buffer made without its texel view");
    assert!(e.to_string().contains("texel view"), "{e}");
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer], &push, [1, 1, 1]);
            Ok(())
        })
        .expect_err("a missing binding");
    assert!(e.to_string().contains("1 bindings"), "{e}");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn the_validation_layer_reports_to_the_tests() {
    // The check that every GPU test makes can fail: an invalid call (a buffer of size 0,
    // VUID-VkBufferCreateInfo-size-00912) reaches the context's messages.
    let ctx = common::context();
    assert!(ctx.validation());
    let info = ash::vk::BufferCreateInfo::default()
        .size(0)
        .usage(ash::vk::BufferUsageFlags::STORAGE_BUFFER);
    // SAFETY: deliberately invalid create info; the buffer, if any, is destroyed at once.
    unsafe {
        if let Ok(b) = ctx.device.create_buffer(&info, None) {
            ctx.device.destroy_buffer(b, None);
        }
    }
    let messages = ctx.validation_messages();
    assert!(
        messages.iter().any(|m| m.contains("size")),
        "no validation message: {messages:?}"
    );
}

#[test]
fn synchronization_validation_is_on() {
    // Two copies into one buffer with no barrier between them: a write-after-write hazard that
    // only synchronization validation reports. (The engine's recorder always puts a barrier
    // there; this records the commands by hand.)
    use ash::vk;
    let ctx = common::context();
    let src = Buffer::from_slice(&ctx, "src", &[1u32; 64]).unwrap();
    let dst = Buffer::<u32>::new(&ctx, "dst", 64, Memory::Device).unwrap();
    let d = &ctx.device;
    // SAFETY: every handle is created, used and destroyed here; the submit is waited for.
    unsafe {
        let pool = d
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family),
                None,
            )
            .unwrap();
        let cmd = d
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )
            .unwrap()[0];
        d.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: 256,
        }];
        d.cmd_copy_buffer(cmd, src.raw(), dst.raw(), &region);
        d.cmd_copy_buffer(cmd, src.raw(), dst.raw(), &region);
        d.end_command_buffer(cmd).unwrap();
        let fence = d
            .create_fence(&vk::FenceCreateInfo::default(), None)
            .unwrap();
        let cmds = [cmd];
        d.queue_submit(
            ctx.queue,
            &[vk::SubmitInfo::default().command_buffers(&cmds)],
            fence,
        )
        .unwrap();
        d.wait_for_fences(&[fence], true, u64::MAX).unwrap();
        d.destroy_fence(fence, None);
        d.destroy_command_pool(pool, None);
    }
    let messages = ctx.validation_messages();
    assert!(
        messages
            .iter()
            .any(|m| m.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")),
        "synchronization validation did not report the hazard: {messages:?}"
    );
}
