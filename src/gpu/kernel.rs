//! Compute kernels: a pipeline made from SPIR-V, a binding table and a push-constant struct,
//! checked against the module's own interface when created: binding kinds, every
//! push-constant scalar's offset and type, the specialization-constant IDs. The reflected
//! access of each binding (`readonly` / `writeonly`) is what the recorder derives barriers
//! from, and the reflected workgroup size is what dispatch sizes come from.

use std::any::TypeId;
use std::ffi::CString;
use std::sync::Arc;

use ash::vk;
use bytemuck::Pod;

use super::reflect::{self, Access, DescriptorKind, Mismatch, Scalar};
use super::Context;
use crate::error::{Error, Result, VkContext};

/// One slot of a kernel's binding table (set 0, binding = index in the table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binding {
    /// A storage buffer.
    Buffer,
    /// A storage image.
    Image,
    /// A storage texel buffer (`imageBuffer`): a [`super::Texels`] view of a buffer. On
    /// lavapipe its `imageLoad` is a gather, where a storage buffer's load is a loop over the
    /// lanes (measured: a quarter of the cost per word read).
    Texels,
    /// A uniform buffer (a [`super::Uniform`]).
    Uniform,
    /// A sampled image with its sampler (`sampler2D`, `sampler2DArray`, `samplerCube`).
    Sampled,
}

impl Binding {
    fn kind(self) -> DescriptorKind {
        match self {
            Binding::Buffer => DescriptorKind::StorageBuffer,
            Binding::Image => DescriptorKind::StorageImage,
            Binding::Texels => DescriptorKind::StorageTexelBuffer,
            Binding::Uniform => DescriptorKind::UniformBuffer,
            Binding::Sampled => DescriptorKind::SampledImage,
        }
    }

    pub(crate) fn descriptor_type(self) -> vk::DescriptorType {
        match self {
            Binding::Buffer => vk::DescriptorType::STORAGE_BUFFER,
            Binding::Image => vk::DescriptorType::STORAGE_IMAGE,
            Binding::Texels => vk::DescriptorType::STORAGE_TEXEL_BUFFER,
            Binding::Uniform => vk::DescriptorType::UNIFORM_BUFFER,
            Binding::Sampled => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        }
    }
}

/// A `#[repr(C)]` push-constant struct (or one of its fields) that can list its scalars, so
/// that the kernel checks each one's offset and type against the shader's block. Implement it
/// for a struct with [`crate::push_constants!`].
pub trait PushConstants: Pod {
    /// Appends `(byte offset, scalar)` for every scalar of `Self`, starting at `base`.
    fn scalars(base: u32, out: &mut Vec<(u32, Scalar)>);
}

macro_rules! scalar_push {
    ($($t:ty => $s:ident),*) => {$(
        impl PushConstants for $t {
            fn scalars(base: u32, out: &mut Vec<(u32, Scalar)>) {
                out.push((base, Scalar::$s));
            }
        }
    )*};
}
scalar_push!(f32 => F32, u32 => U32, i32 => I32, f64 => F64, u64 => U64, i64 => I64);

impl<T: PushConstants, const N: usize> PushConstants for [T; N]
where
    [T; N]: Pod,
{
    fn scalars(base: u32, out: &mut Vec<(u32, Scalar)>) {
        for i in 0..N {
            T::scalars(base + (i * std::mem::size_of::<T>()) as u32, out);
        }
    }
}

/// No push constants.
impl PushConstants for () {
    fn scalars(_: u32, _: &mut Vec<(u32, Scalar)>) {}
}

/// Helper of [`crate::push_constants!`]: the scalars of the field that `_field` selects.
pub fn push_field<S, F: PushConstants>(
    base: u32,
    _field: fn(&S) -> &F,
    out: &mut Vec<(u32, Scalar)>,
) {
    F::scalars(base, out)
}

/// Implements [`crate::gpu::PushConstants`] for a `#[repr(C)]` struct from its field names:
/// `push_constants!(BilateralPush { width, height, space_coeff, range_coeff, range_cutoff });`
/// A field left out is found by the kernel's check (the shader has a scalar the host lacks).
#[macro_export]
macro_rules! push_constants {
    ($t:ty { $($f:ident),* $(,)? }) => {
        impl $crate::gpu::PushConstants for $t {
            fn scalars(base: u32, out: &mut Vec<(u32, $crate::gpu::Scalar)>) {
                $(
                    $crate::gpu::push_field(
                        base + ::core::mem::offset_of!($t, $f) as u32,
                        |s: &$t| &s.$f,
                        out,
                    );
                )*
            }
        }
    };
}

/// The push-constant struct a kernel is created for: [`Push::of`].
pub struct Push {
    size: u32,
    scalars: Vec<(u32, Scalar)>,
    type_id: TypeId,
    type_name: &'static str,
}

impl Push {
    /// The push constants of `P` (`()` for none).
    pub fn of<P: PushConstants>() -> Push {
        let mut scalars = Vec::new();
        P::scalars(0, &mut scalars);
        scalars.sort_by_key(|s| s.0);
        Push {
            size: std::mem::size_of::<P>() as u32,
            scalars,
            type_id: TypeId::of::<P>(),
            type_name: std::any::type_name::<P>(),
        }
    }

    /// No push constants.
    pub fn none() -> Push {
        Push::of::<()>()
    }
}

/// A compute pipeline with its push-descriptor set layout.
pub struct Kernel {
    ctx: Arc<Context>,
    /// The kernel's name (its `glsl/<name>.comp`).
    pub name: &'static str,
    pub(crate) pipeline: vk::Pipeline,
    pub(crate) layout: vk::PipelineLayout,
    set_layout: vk::DescriptorSetLayout,
    pub(crate) bindings: Vec<Binding>,
    /// The reflected access of each binding.
    pub(crate) access: Vec<Access>,
    pub(crate) push_size: u32,
    push_type: TypeId,
    push_type_name: &'static str,
    local_size: [u32; 3],
}

/// Checks the host's declarations against the shader's interface.
fn check(
    iface: &reflect::Interface,
    bindings: &[Binding],
    push: &Push,
    specialization: &[(u32, u32)],
) -> std::result::Result<(), Mismatch> {
    let host: Vec<(u32, DescriptorKind)> = bindings
        .iter()
        .enumerate()
        .map(|(i, b)| (i as u32, b.kind()))
        .collect();
    let shader: Vec<(u32, DescriptorKind)> = iface
        .bindings
        .iter()
        .map(|b| (if b.set == 0 { b.binding } else { u32::MAX }, b.kind))
        .collect();
    if host != shader {
        return Err(Mismatch::Bindings {
            host: format!("{host:?}"),
            shader: format!("{shader:?}"),
        });
    }
    if push.size != iface.push_size {
        return Err(Mismatch::PushSize {
            host: push.size,
            shader: iface.push_size,
        });
    }
    let n = push.scalars.len().max(iface.push_scalars.len());
    for index in 0..n {
        let (h, s) = (push.scalars.get(index), iface.push_scalars.get(index));
        if h != s {
            return Err(Mismatch::PushMember {
                index,
                host: h.copied(),
                shader: s.copied(),
            });
        }
    }
    for (id, _) in specialization {
        // A bool specialization constant has no size in SPIR-V; Vulkan gives it 4 bytes.
        let ok = iface
            .spec_constants
            .iter()
            .any(|(sid, size)| sid == id && (*size == 4 || *size == 0));
        if !ok {
            return Err(Mismatch::SpecConstant {
                id: *id,
                shader: iface.spec_constants.iter().map(|s| s.0).collect(),
            });
        }
    }
    Ok(())
}

impl Kernel {
    /// Creates the kernel `name` from `spirv`, with the binding table `bindings` (binding i of
    /// set 0 is `bindings[i]`), the push-constant struct `push` ([`Push::of`]) and
    /// specialization constants `(constant_id, value)`. The table, every push-constant scalar
    /// and the constant IDs must match the module: a mismatch is an [`Error::Kernel`].
    pub fn new(
        ctx: &Arc<Context>,
        name: &'static str,
        spirv: &[u8],
        bindings: &[Binding],
        push: Push,
        specialization: &[(u32, u32)],
    ) -> Result<Kernel> {
        let mismatch = |mismatch| Error::Kernel {
            kernel: name,
            mismatch,
        };
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv))
            .map_err(|e| mismatch(Mismatch::Malformed(e.to_string())))?;
        let iface = reflect::interface(&words).map_err(mismatch)?;
        check(&iface, bindings, &push, specialization).map_err(mismatch)?;
        let device = &ctx.device;
        let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(i as u32)
                    .descriptor_type(b.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let entries: Vec<vk::SpecializationMapEntry> = specialization
            .iter()
            .enumerate()
            .map(|(i, (id, _))| vk::SpecializationMapEntry {
                constant_id: *id,
                offset: (i * 4) as u32,
                size: 4,
            })
            .collect();
        let data: Vec<u8> = specialization
            .iter()
            .flat_map(|(_, v)| v.to_ne_bytes())
            .collect();
        let entry = CString::new("main").expect("no NUL in main");
        // Every handle made below is destroyed on each error path after it.
        // SAFETY: every create info outlives its call; handles are destroyed in Drop or on the
        // error path.
        unsafe {
            let set_layout = device
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default()
                        .flags(vk::DescriptorSetLayoutCreateFlags::PUSH_DESCRIPTOR_KHR)
                        .bindings(&layout_bindings),
                    None,
                )
                .vk(&format!("vkCreateDescriptorSetLayout({name})"))?;
            let ranges = [vk::PushConstantRange::default()
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
                .size(push.size)];
            let set_layouts = [set_layout];
            let mut layout_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
            if push.size > 0 {
                layout_info = layout_info.push_constant_ranges(&ranges);
            }
            let layout = match device.create_pipeline_layout(&layout_info, None) {
                Ok(l) => l,
                Err(e) => {
                    device.destroy_descriptor_set_layout(set_layout, None);
                    return Err(e).vk(&format!("vkCreatePipelineLayout({name})"));
                }
            };
            let destroy_layouts = || {
                device.destroy_pipeline_layout(layout, None);
                device.destroy_descriptor_set_layout(set_layout, None);
            };
            let module = match device
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
            {
                Ok(m) => m,
                Err(e) => {
                    destroy_layouts();
                    return Err(e).vk(&format!("vkCreateShaderModule({name})"));
                }
            };
            let spec = vk::SpecializationInfo::default()
                .map_entries(&entries)
                .data(&data);
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(&entry)
                .specialization_info(&spec);
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(layout)];
            let pipeline = device.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            device.destroy_shader_module(module, None);
            let pipeline = match pipeline {
                Ok(p) => p[0],
                Err((_, e)) => {
                    destroy_layouts();
                    return Err(e).vk(&format!("vkCreateComputePipelines({name})"));
                }
            };
            ctx.set_name(pipeline, name);
            Ok(Kernel {
                ctx: ctx.clone(),
                name,
                pipeline,
                layout,
                set_layout,
                bindings: bindings.to_vec(),
                access: iface.bindings.iter().map(|b| b.access).collect(),
                push_size: push.size,
                push_type: push.type_id,
                push_type_name: push.type_name,
                local_size: iface.local_size,
            })
        }
    }

    /// The raw pipeline (for commands recorded by hand, as the tests do).
    pub fn pipeline(&self) -> vk::Pipeline {
        self.pipeline
    }

    /// The raw pipeline layout (set 0 is the push-descriptor set).
    pub fn pipeline_layout(&self) -> vk::PipelineLayout {
        self.layout
    }

    /// The workgroup size the shader declares (`local_size_x/y/z`).
    pub fn local_size(&self) -> [u32; 3] {
        self.local_size
    }

    /// The workgroups that cover `x` by `y` invocations (one per item; a kernel doing several
    /// items per invocation is given the count of invocations, e.g. `width.div_ceil(4)`).
    pub fn groups_for(&self, x: u32, y: u32) -> [u32; 3] {
        [
            x.div_ceil(self.local_size[0]),
            y.div_ceil(self.local_size[1]),
            1,
        ]
    }

    /// The kernel, when its workgroup size is `local` (for a host that sizes dispatches from
    /// a constant of its own, as tracking's pixel blocks): else an [`Error::Kernel`].
    pub fn with_local_size(self, local: [u32; 3]) -> Result<Kernel> {
        if local == self.local_size {
            Ok(self)
        } else {
            Err(Error::Kernel {
                kernel: self.name,
                mismatch: Mismatch::LocalSize {
                    host: local,
                    shader: self.local_size,
                },
            })
        }
    }

    /// Whether `P` is the push-constant struct the kernel was created for.
    pub(crate) fn check_push<P: Pod>(&self) -> std::result::Result<(), String> {
        if TypeId::of::<P>() == self.push_type {
            Ok(())
        } else {
            Err(format!(
                "dispatch of {}: push constants of type {} given, {} expected",
                self.name,
                std::any::type_name::<P>(),
                self.push_type_name
            ))
        }
    }
}

impl Drop for Kernel {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // SAFETY: a kernel is dropped after the submits that used it completed (the context
        // waits for every submit before it returns).
        unsafe {
            self.ctx.device.destroy_pipeline(self.pipeline, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
            self.ctx
                .device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
