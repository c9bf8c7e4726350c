//! Compute kernels: a pipeline made from SPIR-V, a binding table and a push-constant struct,
//! checked against the module's own interface when created.

use std::ffi::CString;
use std::sync::Arc;

use ash::vk;

use super::reflect::{self, DescriptorKind};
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
    pub(crate) push_size: u32,
}

impl Kernel {
    /// Creates the kernel `name` from `spirv`, with the binding table `bindings` (binding i of
    /// set 0 is `bindings[i]`), a push-constant block of `push_size` bytes (0 for none) and
    /// specialization constants `(constant_id, value)`. The table and the push size must match
    /// the module: a mismatch is an error naming the kernel.
    pub fn new(
        ctx: &Arc<Context>,
        name: &'static str,
        spirv: &[u8],
        bindings: &[Binding],
        push_size: usize,
        specialization: &[(u32, u32)],
    ) -> Result<Kernel> {
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv))
            .map_err(|e| Error::Internal(format!("kernel {name}: bad SPIR-V: {e}")))?;
        let iface = reflect::interface(&words)
            .map_err(|e| Error::Internal(format!("kernel {name}: {e}")))?;
        let expected: Vec<(u32, u32, DescriptorKind)> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let kind = match b {
                    Binding::Buffer => DescriptorKind::StorageBuffer,
                    Binding::Image => DescriptorKind::StorageImage,
                    Binding::Texels => DescriptorKind::StorageTexelBuffer,
                };
                (0, i as u32, kind)
            })
            .collect();
        if iface.bindings != expected {
            return Err(Error::Internal(format!(
                "kernel {name}: the host's binding table {expected:?} does not match the shader's {:?}",
                iface.bindings
            )));
        }
        if iface.push_constant_size as usize != push_size {
            return Err(Error::Internal(format!(
                "kernel {name}: the host's push constants are {push_size} bytes, the shader's {}",
                iface.push_constant_size
            )));
        }
        let device = &ctx.device;
        let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(i as u32)
                    .descriptor_type(match b {
                        Binding::Buffer => vk::DescriptorType::STORAGE_BUFFER,
                        Binding::Image => vk::DescriptorType::STORAGE_IMAGE,
                        Binding::Texels => vk::DescriptorType::STORAGE_TEXEL_BUFFER,
                    })
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        // SAFETY: every create info below outlives its call; handles are destroyed in Drop or
        // on the error path.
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
                .size(push_size as u32)];
            let set_layouts = [set_layout];
            let mut layout_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
            if push_size > 0 {
                layout_info = layout_info.push_constant_ranges(&ranges);
            }
            let layout = device
                .create_pipeline_layout(&layout_info, None)
                .vk(&format!("vkCreatePipelineLayout({name})"))?;
            let module = device
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
                .vk(&format!("vkCreateShaderModule({name})"))?;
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
            let spec = vk::SpecializationInfo::default()
                .map_entries(&entries)
                .data(&data);
            let entry = CString::new("main").unwrap();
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
                    device.destroy_pipeline_layout(layout, None);
                    device.destroy_descriptor_set_layout(set_layout, None);
                    return Err(Error::Vulkan {
                        context: format!("vkCreateComputePipelines({name})"),
                        result: e,
                    });
                }
            };
            Ok(Kernel {
                ctx: ctx.clone(),
                name,
                pipeline,
                layout,
                set_layout,
                bindings: bindings.to_vec(),
                push_size: push_size as u32,
            })
        }
    }
}

impl Drop for Kernel {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // SAFETY: every submit waits, so the pipeline is idle.
        unsafe {
            self.ctx.device.destroy_pipeline(self.pipeline, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
            self.ctx
                .device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
