//! The GPU layer: kernels are checked against their SPIR-V, buffers and images round-trip,
//! barriers come from declared use, the timeline defers destruction.

mod common;

use arlight::abi::bilateral::BilateralPush;
use arlight::error::Error;
use arlight::gpu::{
    Binding, Buffer, Context, ContextOptions, Image, ImageDesc, ImageKind, Instance, Kernel,
    Memory, Mismatch, Push, Sampler, SamplerDesc, SubmitOptions, Uniform,
};

#[test]
fn kernel_interface_is_checked() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let push = Push::of::<BilateralPush>;
    assert!(Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Texels, Binding::Buffer],
        push(),
        &[]
    )
    .is_ok());
    let e = Kernel::new(&ctx, "bilateral", spv, &[Binding::Texels], push(), &[])
        .err()
        .expect("a missing binding is an error");
    assert!(e.to_string().contains("binding table"), "{e}");
    let e = Kernel::new(
        &ctx,
        "bilateral",
        spv,
        &[Binding::Texels, Binding::Image],
        push(),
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
        push(),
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
        Push::of::<LongerPush>(),
        &[],
    )
    .err()
    .expect("a wrong push size is an error");
    assert!(
        matches!(
            e,
            Error::Kernel {
                mismatch: Mismatch::PushSize {
                    host: 24,
                    shader: 20
                },
                ..
            }
        ),
        "{e}"
    );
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
    let texels: Vec<u32> = (0..128).map(|i| i * 7 + 3).collect();
    let to_image = Buffer::from_slice(&ctx, "to_image", &texels).unwrap();
    let from_image = Buffer::<u32>::new(&ctx, "from_image", 128, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&up, &dev);
        rec.copy(&dev, &down);
        rec.copy_buffer_to_image(&to_image, &image);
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

#[test]
fn a_wrong_dispatch_is_an_error_not_a_gpu_fault() {
    let ctx = common::context();
    let push = BilateralPush {
        width: 16,
        height: 8,
        space_coeff: -0.1,
        range_coeff: -500.0,
        range_cutoff: 0.09,
    };
    let kernel = bilateral(&ctx);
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
    let e = ctx
        .submit(None, |rec| {
            rec.dispatch(&kernel, &[&buffer.texels(), &buffer], &[0u32; 5], [1, 1, 1]);
            Ok(())
        })
        .expect_err("push constants of another type");
    assert!(e.to_string().contains("push constants of type"), "{e}");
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
    submit_by_hand(&ctx, |d, cmd| unsafe {
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: 256,
        }];
        d.cmd_copy_buffer(cmd, src.raw(), dst.raw(), &region);
        d.cmd_copy_buffer(cmd, src.raw(), dst.raw(), &region);
    });
    let messages = ctx.validation_messages();
    assert!(
        messages
            .iter()
            .any(|m| m.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")),
        "synchronization validation did not report the hazard: {messages:?}"
    );
    // The buffers' debug names reach the messages.
    assert!(
        messages.iter().any(|m| m.contains("[dst]")),
        "the message does not name the buffer: {messages:?}"
    );
}

/// 4 more bytes than the shader's block.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct LongerPush {
    push: BilateralPush,
    extra: u32,
}
arlight::push_constants!(LongerPush { push, extra });

/// The shader's size, but `width` is a float.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FloatWidthPush {
    width: f32,
    height: u32,
    space_coeff: f32,
    range_coeff: f32,
    range_cutoff: f32,
}
arlight::push_constants!(FloatWidthPush {
    width,
    height,
    space_coeff,
    range_coeff,
    range_cutoff
});

/// The shader's size and types, but a field left out of the table.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ForgottenPush {
    width: u32,
    height: u32,
    space_coeff: f32,
    range_coeff: f32,
    range_cutoff: f32,
}
arlight::push_constants!(ForgottenPush {
    width,
    height,
    space_coeff,
    range_coeff
});

fn bilateral(ctx: &std::sync::Arc<Context>) -> Kernel {
    Kernel::new(
        ctx,
        "bilateral",
        arlight::spirv!("bilateral"),
        &[Binding::Texels, Binding::Buffer],
        Push::of::<BilateralPush>(),
        &[],
    )
    .unwrap()
}

fn mismatch(e: Error) -> Mismatch {
    match e {
        Error::Kernel { kernel, mismatch } => {
            assert_eq!(kernel, "bilateral");
            mismatch
        }
        e => panic!("not a kernel mismatch: {e}"),
    }
}

#[test]
fn push_members_spec_ids_and_local_size_are_checked() {
    let ctx = common::context();
    let spv = arlight::spirv!("bilateral");
    let make = |push: Push, spec: &[(u32, u32)]| {
        Kernel::new(
            &ctx,
            "bilateral",
            spv,
            &[Binding::Texels, Binding::Buffer],
            push,
            spec,
        )
    };
    let e = mismatch(
        make(Push::of::<FloatWidthPush>(), &[])
            .err()
            .expect("a float width"),
    );
    assert_eq!(
        e,
        Mismatch::PushMember {
            index: 0,
            host: Some((0, arlight::gpu::Scalar::F32)),
            shader: Some((0, arlight::gpu::Scalar::U32)),
        }
    );
    assert!(e.to_string().contains("F32 at byte 0"), "{e}");
    let e = mismatch(
        make(Push::of::<ForgottenPush>(), &[])
            .err()
            .expect("a field left out"),
    );
    assert_eq!(
        e,
        Mismatch::PushMember {
            index: 4,
            host: None,
            shader: Some((16, arlight::gpu::Scalar::F32)),
        }
    );
    let e = mismatch(
        make(Push::of::<BilateralPush>(), &[(7, 3)])
            .err()
            .expect("no constant 7"),
    );
    assert_eq!(
        e,
        Mismatch::SpecConstant {
            id: 7,
            shader: vec![0, 1]
        }
    );
    let e = mismatch(make(Push::none(), &[]).err().expect("no push constants"));
    assert_eq!(
        e,
        Mismatch::PushSize {
            host: 0,
            shader: 20
        }
    );
    let mut bad = spv.to_vec();
    bad[0] ^= 0xff;
    let e = mismatch(
        Kernel::new(&ctx, "bilateral", &bad, &[], Push::none(), &[])
            .err()
            .expect("a module with a bad magic number"),
    );
    assert!(matches!(e, Mismatch::Malformed(_)), "{e}");
    // The radius is constant 0 and the rows per invocation constant 1; the local size is the
    // shader's (8 x 1: one strip of 8 pixels per invocation), and dispatch sizes follow it.
    let k = make(Push::of::<BilateralPush>(), &[(0, 2), (1, 64)]).unwrap();
    assert_eq!(k.local_size(), [8, 1, 1]);
    assert_eq!(k.groups_for(640 / 8, 480 / 64), [10, 7, 1]);
    assert_eq!(k.groups_for(161, 1), [21, 1, 1]);
    let mark = Kernel::new(
        &ctx,
        "lights_mark",
        arlight::spirv!("lights_mark"),
        &[Binding::Buffer; 2],
        Push::of::<arlight::abi::lights::LightsPush>(),
        &[],
    )
    .unwrap();
    assert_eq!(mark.local_size(), [64, 1, 1]);
    let e = mismatch(k.with_local_size([64, 1, 1]).err().expect("8x1, not 64"));
    assert_eq!(
        e,
        Mismatch::LocalSize {
            host: [64, 1, 1],
            shader: [8, 1, 1]
        }
    );
    assert_eq!(mark.groups_for(65, 1), [2, 1, 1]);
    common::assert_no_validation_messages(&ctx);
}

const W: u32 = 16;
const H: u32 = 8;

fn constant_depth(ctx: &std::sync::Arc<Context>, name: &str, value: f32) -> Buffer<f32> {
    Buffer::from_slice(ctx, name, &vec![value; (W * H) as usize])
        .unwrap()
        .with_texels()
        .unwrap()
}

fn device(ctx: &std::sync::Arc<Context>, name: &str) -> Buffer<f32> {
    Buffer::new(ctx, name, (W * H) as usize, Memory::Device)
        .unwrap()
        .with_texels()
        .unwrap()
}

fn push() -> BilateralPush {
    BilateralPush {
        width: W,
        height: H,
        space_coeff: -0.1,
        range_coeff: -500.0,
        range_cutoff: 0.09,
    }
}

#[test]
fn independent_dispatches_get_no_barrier_and_dependent_ones_do() {
    // Bilateral of a constant depth is that depth. a -> oa and b -> ob touch different
    // buffers: no barrier between them. oa -> oc reads what the first wrote (read after
    // write), ob -> oc writes oc again (write after write): each gets one. Synchronization
    // validation checks that each barrier that is left out was not needed, and the contents
    // that each one that is there was placed right.
    let ctx = common::context();
    let kernel = bilateral(&ctx);
    let (a, b) = (
        constant_depth(&ctx, "a", 1.5),
        constant_depth(&ctx, "b", 2.5),
    );
    let (oa, ob, oc) = (device(&ctx, "oa"), device(&ctx, "ob"), device(&ctx, "oc"));
    let read = Buffer::<f32>::new(&ctx, "read", (W * H) as usize, Memory::Readback).unwrap();
    let read_a = Buffer::<f32>::new(&ctx, "read_a", (W * H) as usize, Memory::Readback).unwrap();
    let groups = kernel.groups_for(W / 4, H);
    let counts = ctx
        .submit(None, |rec| {
            let mut n = vec![rec.barriers()];
            rec.dispatch(&kernel, &[&a.texels(), &oa], &push(), groups);
            rec.dispatch(&kernel, &[&b.texels(), &ob], &push(), groups);
            n.push(rec.barriers());
            rec.dispatch(&kernel, &[&oa.texels(), &oc], &push(), groups);
            n.push(rec.barriers());
            rec.copy(&oc, &read_a);
            n.push(rec.barriers());
            rec.dispatch(&kernel, &[&ob.texels(), &oc], &push(), groups);
            n.push(rec.barriers());
            rec.copy(&oc, &read);
            n.push(rec.barriers());
            Ok(n)
        })
        .unwrap();
    // The first barrier orders the command buffer after earlier submits.
    assert_eq!(counts, vec![1, 1, 2, 3, 4, 5]);
    let near = |v: &[f32], d: f32| v.iter().all(|&x| (x - d).abs() < 1e-5);
    assert!(near(read_a.read().unwrap(), 1.5), "{:?}", read_a.read());
    assert!(near(read.read().unwrap(), 2.5), "{:?}", read.read());
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn write_after_read_and_write_after_write_get_barriers() {
    let ctx = common::context();
    let kernel = bilateral(&ctx);
    let a = device(&ctx, "a");
    let out = device(&ctx, "out");
    let read = Buffer::<f32>::new(&ctx, "read", (W * H) as usize, Memory::Readback).unwrap();
    let groups = kernel.groups_for(W / 4, H);
    let counts = ctx
        .submit(None, |rec| {
            let mut n = vec![rec.barriers()];
            rec.fill(&a, 1.0f32.to_bits());
            rec.fill(&a, 3.0f32.to_bits()); // write after write
            n.push(rec.barriers());
            rec.dispatch(&kernel, &[&a.texels(), &out], &push(), groups); // read after write
            n.push(rec.barriers());
            rec.fill(&a, 0); // write after read
            n.push(rec.barriers());
            rec.fill(&read, 0); // a new buffer: no hazard
            n.push(rec.barriers());
            rec.copy(&out, &read); // read after write (out), write after write (read)
            n.push(rec.barriers());
            Ok(n)
        })
        .unwrap();
    assert_eq!(counts, vec![1, 2, 3, 4, 4, 5]);
    assert!(
        read.read().unwrap().iter().all(|&d| (d - 3.0).abs() < 1e-5),
        "{:?}",
        read.read()
    );
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_missing_dispatch_barrier_is_a_hazard() {
    // The hazard the recorder prevents, recorded without it: a dispatch reads what a fill
    // wrote, with no barrier between. Synchronization validation must report it (so the tests
    // above, which pass clean, would fail if the recorder left such a barrier out).
    use ash::vk;
    let ctx = common::context();
    let kernel = bilateral(&ctx);
    let a = device(&ctx, "a");
    let out = device(&ctx, "out");
    submit_by_hand(&ctx, |d, cmd| unsafe {
        d.cmd_fill_buffer(cmd, a.raw(), 0, vk::WHOLE_SIZE, 0);
        // The recorder's dispatch path, by hand: bind and push, no barrier.
        let _ = &kernel;
        let view = [a.texel_view()];
        let info = [vk::DescriptorBufferInfo {
            buffer: out.raw(),
            offset: 0,
            range: vk::WHOLE_SIZE,
        }];
        let writes = [
            vk::WriteDescriptorSet::default()
                .dst_binding(0)
                .descriptor_type(vk::DescriptorType::STORAGE_TEXEL_BUFFER)
                .texel_buffer_view(&view),
            vk::WriteDescriptorSet::default()
                .dst_binding(1)
                .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                .buffer_info(&info),
        ];
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, kernel.pipeline());
        ctx.push_descriptor.cmd_push_descriptor_set(
            cmd,
            vk::PipelineBindPoint::COMPUTE,
            kernel.pipeline_layout(),
            0,
            &writes,
        );
        d.cmd_push_constants(
            cmd,
            kernel.pipeline_layout(),
            vk::ShaderStageFlags::COMPUTE,
            0,
            bytemuck::bytes_of(&push()),
        );
        d.cmd_dispatch(cmd, 1, 1, 1);
    });
    let messages = ctx.validation_messages();
    assert!(
        messages
            .iter()
            .any(|m| m.contains("SYNC-HAZARD-READ-AFTER-WRITE") && m.contains("[a]")),
        "synchronization validation did not report the hazard: {messages:?}"
    );
}

#[test]
fn layered_cube_and_sampled_images_round_trip_and_blit() {
    use ash::vk;
    let ctx = common::context();
    for (kind, layers, storage) in [
        (ImageKind::Flat, 1, false),
        (ImageKind::Layered(3), 3, true),
        (ImageKind::Cube, 6, true),
        (ImageKind::Cube, 6, false),
    ] {
        let desc = ImageDesc {
            width: 8,
            height: 8,
            format: vk::Format::R32_UINT,
            kind,
            storage,
            sampled: true,
        };
        let n = 64 * layers;
        let texels: Vec<u32> = (0..n as u32).map(|i| i ^ 0x5a5a).collect();
        let up = Buffer::from_slice(&ctx, "up", &texels).unwrap();
        let src = Image::with(&ctx, "src", &desc).unwrap();
        let dst = Image::with(&ctx, "dst", &desc).unwrap();
        let down = Buffer::<u32>::new(&ctx, "down", n, Memory::Readback).unwrap();
        let down2 = Buffer::<u32>::new(&ctx, "down2", n, Memory::Readback).unwrap();
        ctx.submit(None, |rec| {
            rec.copy_buffer_to_image(&up, &src);
            rec.copy_image_to_buffer(&src, &down);
            rec.blit(&src, &dst, vk::Filter::NEAREST);
            Ok(())
        })
        .unwrap();
        // A later submit finds dst in its resting layout again.
        ctx.submit(None, |rec| {
            rec.copy_image_to_buffer(&dst, &down2);
            Ok(())
        })
        .unwrap();
        assert_eq!(down.read().unwrap(), &texels[..], "{kind:?}");
        assert_eq!(down2.read().unwrap(), &texels[..], "{kind:?} blit");
        assert_eq!(src.layers, layers as u32);
    }
    let sampler = Sampler::new(
        &ctx,
        "linear",
        &SamplerDesc {
            filter: vk::Filter::LINEAR,
            address: vk::SamplerAddressMode::CLAMP_TO_EDGE,
        },
    )
    .unwrap();
    drop(sampler);
    let cube_not_square = Image::with(
        &ctx,
        "bad",
        &ImageDesc {
            width: 8,
            height: 4,
            format: vk::Format::R32_UINT,
            kind: ImageKind::Cube,
            storage: true,
            sampled: false,
        },
    );
    assert!(cube_not_square.is_err());
    let mut u = Uniform::new(&ctx, "frame", &[1.0f32, 2.0, 3.0, 4.0]).unwrap();
    u.set(&[5.0, 6.0, 7.0, 8.0]).unwrap();
    assert_eq!(u.get().unwrap(), [5.0, 6.0, 7.0, 8.0]);
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_buffer_dropped_in_flight_waits_for_the_timeline() {
    // The submit waits on a semaphore the host signals later, so it is still in flight when
    // its source buffer is dropped: the buffer is retired, not destroyed, until the timeline
    // passes the submit.
    use ash::vk;
    let ctx = common::context();
    let gate = {
        let mut t = vk::SemaphoreTypeCreateInfo::default()
            .semaphore_type(vk::SemaphoreType::TIMELINE)
            .initial_value(0);
        // SAFETY: valid device; destroyed below.
        unsafe {
            ctx.device
                .create_semaphore(&vk::SemaphoreCreateInfo::default().push_next(&mut t), None)
                .unwrap()
        }
    };
    let data: Vec<u32> = (0..256).map(|i| i * 3).collect();
    let up = Buffer::from_slice(&ctx, "up", &data).unwrap();
    let down = Buffer::<u32>::new(&ctx, "down", 256, Memory::Readback).unwrap();
    let options = SubmitOptions {
        wait: vec![(gate, 1, vk::PipelineStageFlags2::ALL_COMMANDS)],
        signal: vec![],
        no_wait: true,
    };
    let ((), value) = ctx
        .submit_with(None, &options, |rec| {
            rec.copy(&up, &down);
            Ok(())
        })
        .unwrap();
    assert_eq!(ctx.completed_value().unwrap(), value - 1);
    drop(up);
    assert_eq!(ctx.retired_count(), 1);
    // SAFETY: valid timeline semaphore.
    unsafe {
        ctx.device
            .signal_semaphore(&vk::SemaphoreSignalInfo::default().semaphore(gate).value(1))
            .unwrap();
    }
    ctx.wait_for(value).unwrap();
    assert_eq!(ctx.retired_count(), 0);
    assert_eq!(down.read().unwrap(), &data[..]);
    // A waited submit signals the next value.
    let ((), next) = ctx
        .submit_with(None, &SubmitOptions::default(), |_| Ok(()))
        .unwrap();
    assert_eq!(next, value + 1);
    assert_eq!(ctx.completed_value().unwrap(), next);
    // SAFETY: nothing waits on it now.
    unsafe { ctx.device.destroy_semaphore(gate, None) };
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_present_test_constrains_the_queue_family() {
    let options = ContextOptions {
        validation: true,
        device_filter: std::env::var("ARLIGHT_DEVICE").ok(),
    };
    let none = |_: ash::vk::PhysicalDevice, _: u32| false;
    let e = Context::with_instance(Instance::new(true).unwrap(), &options, Some(&none))
        .err()
        .expect("no family can present");
    assert!(e.to_string().contains("present"), "{e}");
    let first = |_: ash::vk::PhysicalDevice, family: u32| family == 0;
    let ctx = Context::with_instance(Instance::new(true).unwrap(), &options, Some(&first)).unwrap();
    assert_eq!(ctx.queue_family, 0);
    common::assert_no_validation_messages(&ctx);
}

/// Twin of `Frame` in glsl/test/gpu_sample.comp (std140).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameConstants {
    layers: u32,
    size: u32,
    offset: f32,
    unused: f32,
}

#[test]
fn a_kernel_samples_layered_and_cube_images_and_reads_a_uniform_buffer() {
    use ash::vk;
    let ctx = common::context();
    let kernel = Kernel::new(
        &ctx,
        "gpu_sample",
        arlight::spirv!("gpu_sample"),
        &[
            Binding::Uniform,
            Binding::Sampled,
            Binding::Sampled,
            Binding::Buffer,
        ],
        Push::none(),
        &[],
    )
    .unwrap();
    let (n, layers) = (8u32, 3u32);
    let desc = |kind| ImageDesc {
        width: n,
        height: n,
        format: vk::Format::R32_SFLOAT,
        kind,
        storage: false,
        sampled: true,
    };
    let layered = Image::with(&ctx, "layered", &desc(ImageKind::Layered(layers))).unwrap();
    let cube = Image::with(&ctx, "cube", &desc(ImageKind::Cube)).unwrap();
    let texels: Vec<f32> = (0..layers * n * n)
        .map(|i| (i / (n * n)) as f32 * 1000.0 + (i % (n * n)) as f32)
        .collect();
    let faces: Vec<f32> = (0..6 * n * n).map(|i| (i / (n * n)) as f32 + 1.0).collect();
    let texels_up = Buffer::from_slice(&ctx, "texels_up", &texels).unwrap();
    let faces_up = Buffer::from_slice(&ctx, "faces_up", &faces).unwrap();
    let mut frame = Uniform::new(
        &ctx,
        "frame",
        &FrameConstants {
            layers,
            size: n,
            offset: 0.0,
            unused: 0.0,
        },
    )
    .unwrap();
    let sampler = Sampler::new(
        &ctx,
        "nearest",
        &SamplerDesc {
            filter: vk::Filter::NEAREST,
            address: vk::SamplerAddressMode::CLAMP_TO_EDGE,
        },
    )
    .unwrap();
    let count = (layers * n * n + 6) as usize;
    let out = Buffer::<f32>::new(&ctx, "samples", count, Memory::Device).unwrap();
    let read = Buffer::<f32>::new(&ctx, "samples.read", count, Memory::Readback).unwrap();
    let run = |frame: &Uniform<FrameConstants>, upload: bool| {
        ctx.submit(None, |rec| {
            if upload {
                rec.copy_buffer_to_image(&texels_up, &layered);
                rec.copy_buffer_to_image(&faces_up, &cube);
            }
            rec.dispatch(
                &kernel,
                &[
                    frame,
                    &layered.sampled(&sampler),
                    &cube.sampled(&sampler),
                    &out,
                ],
                &(),
                kernel.groups_for(n, n),
            );
            rec.copy(&out, &read);
            Ok(())
        })
        .unwrap();
    };
    run(&frame, true);
    let got = read.read().unwrap();
    assert_eq!(&got[..texels.len()], &texels[..]);
    assert_eq!(&got[texels.len()..], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    // The next frame's constants, the images as the last submit left them.
    frame
        .set(&FrameConstants {
            layers,
            size: n,
            offset: 0.5,
            unused: 0.0,
        })
        .unwrap();
    run(&frame, false);
    let got = read.read().unwrap();
    assert!(got[..texels.len()]
        .iter()
        .zip(&texels)
        .all(|(g, t)| *g == t + 0.5));
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn the_envbox_objects_run_without_barriers_between_them() {
    // Each object's box is its own buffers: recorded stage by stage over the objects, the
    // boxes' fills, scatters and updates follow each other without barriers, so the barrier
    // count does not grow with the objects (the old recorder put 3 per object).
    use arlight::config::{EnvboxConfig, Material, ObjectKind, VirtualObject};
    use arlight::stages::envbox::Envbox;
    let ctx = common::context();
    let cfg = EnvboxConfig {
        face_size: 8,
        ..Default::default()
    };
    let (w, h) = (32u32, 24u32);
    let depth = Buffer::<f32>::new(&ctx, "depth", (w * h) as usize, Memory::Device)
        .unwrap()
        .with_texels()
        .unwrap();
    let colour = Buffer::<u32>::new(&ctx, "colour", (w * h) as usize, Memory::Device)
        .unwrap()
        .with_texels()
        .unwrap();
    let k = arlight::camera::Intrinsics {
        fx: 30.0,
        fy: 30.0,
        cx: 16.0,
        cy: 12.0,
    };
    let object = |x: f64| VirtualObject {
        kind: ObjectKind::Sphere,
        centre: [x, 0.0, 1.5],
        radius: 0.05,
        material: Material::Phong,
        colour: None,
    };
    let mut counts = Vec::new();
    for n in [1, 4] {
        let objects: Vec<VirtualObject> = (0..n).map(|i| object(i as f64 * 0.2)).collect();
        let envbox = Envbox::new(&ctx, &cfg, &objects, (w * h) as usize).unwrap();
        let barriers = ctx
            .submit(None, |rec| {
                rec.fill(&depth, 1.0f32.to_bits());
                rec.fill(&colour, 0xff80_8080);
                let before = rec.barriers();
                let t_wc = glam::DMat4::IDENTITY;
                envbox.record(rec, &depth, &colour, None, &t_wc, &k, (w, h));
                Ok(rec.barriers() - before)
            })
            .unwrap();
        counts.push(barriers);
    }
    // Before the scatters (their reads of the depth, their writes after the fills) and
    // before the updates: two, for one object and for four.
    assert_eq!(counts, vec![2, 2]);
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_parallel_group_shares_one_barrier_and_refuses_dependent_commands() {
    let ctx = common::context();
    let kernel = bilateral(&ctx);
    let ins: Vec<Buffer<f32>> = (0..3).map(|i| device(&ctx, &format!("in{i}"))).collect();
    let outs: Vec<Buffer<f32>> = (0..3).map(|i| device(&ctx, &format!("out{i}"))).collect();
    let reads: Vec<Buffer<f32>> = (0..3)
        .map(|i| {
            Buffer::new(
                &ctx,
                &format!("read{i}"),
                (W * H) as usize,
                Memory::Readback,
            )
            .unwrap()
        })
        .collect();
    let groups = kernel.groups_for(W / 4, H);
    let counts = ctx
        .submit(None, |rec| {
            let mut n = vec![rec.barriers()];
            rec.parallel(|rec| {
                for (i, b) in ins.iter().enumerate() {
                    rec.fill(b, (i as f32 + 1.0).to_bits());
                }
            });
            n.push(rec.barriers());
            // Each dispatch reads what one fill wrote: one barrier for the three.
            rec.parallel(|rec| {
                for (i, o) in ins.iter().zip(&outs) {
                    rec.dispatch(&kernel, &[&i.texels(), o], &push(), groups);
                }
            });
            n.push(rec.barriers());
            rec.parallel(|rec| {
                for (o, r) in outs.iter().zip(&reads) {
                    rec.copy(o, r);
                }
            });
            n.push(rec.barriers());
            Ok(n)
        })
        .unwrap();
    assert_eq!(counts, vec![1, 1, 2, 3]);
    for (i, r) in reads.iter().enumerate() {
        let d = i as f32 + 1.0;
        assert!(
            r.read().unwrap().iter().all(|&x| (x - d).abs() < 1e-5),
            "{i}: {:?}",
            r.read()
        );
    }
    let e = ctx
        .submit(None, |rec| {
            rec.parallel(|rec| {
                rec.fill(&ins[0], 0);
                rec.dispatch(&kernel, &[&ins[0].texels(), &outs[0]], &push(), groups);
            });
            Ok(())
        })
        .expect_err("a dispatch reading what a fill of its group writes");
    assert!(e.to_string().contains("not independent"), "{e}");
    common::assert_no_validation_messages(&ctx);
}

/// Records one command buffer by hand with `body` (which gets the device and the buffer in
/// the recording state), submits it and waits: for the canaries that leave out a barrier the
/// recorder would put there.
fn submit_by_hand(
    ctx: &arlight::gpu::Context,
    body: impl FnOnce(&ash::Device, ash::vk::CommandBuffer),
) {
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
        body(d, cmd);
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
