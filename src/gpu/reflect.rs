//! SPIR-V reflection through `spirq`: what a compute module's interface is (its descriptor
//! bindings with their access, the push-constant block flattened to scalars, the
//! specialization-constant IDs and the workgroup size), and the typed mismatches between that
//! interface and what the host declares.

use std::fmt;

use spirq::prelude::*;
use spirq::spirv::ExecutionMode;
use spirq::ty::ScalarType;

/// What a descriptor binding is, as the shader declares it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DescriptorKind {
    StorageBuffer,
    StorageImage,
    StorageTexelBuffer,
    UniformBuffer,
    SampledImage,
    Other,
}

/// How the shader may touch a binding: from its `NonWritable` / `NonReadable` decorations
/// (GLSL `readonly` / `writeonly`); a binding with neither is read and written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Read,
    Write,
    ReadWrite,
}

impl Access {
    pub fn reads(self) -> bool {
        self != Access::Write
    }
    pub fn writes(self) -> bool {
        self != Access::Read
    }
}

/// One scalar of a push-constant block: 32 or 64 bits, float, signed or unsigned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scalar {
    F32,
    U32,
    I32,
    F64,
    U64,
    I64,
}

impl Scalar {
    /// Size in bytes.
    pub fn size(self) -> u32 {
        match self {
            Scalar::F32 | Scalar::U32 | Scalar::I32 => 4,
            Scalar::F64 | Scalar::U64 | Scalar::I64 => 8,
        }
    }
}

/// A descriptor binding of set 0.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReflectedBinding {
    pub set: u32,
    pub binding: u32,
    pub kind: DescriptorKind,
    pub access: Access,
}

/// The interface of a SPIR-V compute module.
#[derive(Clone, Debug, Default)]
pub struct Interface {
    /// Sorted by (set, binding); variables that alias one binding (a buffer read as `uint[]`
    /// and as `uvec4[]`) are merged, their access joined.
    pub bindings: Vec<ReflectedBinding>,
    /// Size in bytes of the push-constant block (0 when none).
    pub push_size: u32,
    /// The push-constant block flattened to its scalars: (byte offset, scalar), by offset.
    pub push_scalars: Vec<(u32, Scalar)>,
    /// The specialization constants: (constant_id, size in bytes).
    pub spec_constants: Vec<(u32, u32)>,
    /// The workgroup size (`local_size_x/y/z`).
    pub local_size: [u32; 3],
}

/// A difference between a kernel's shader and what the host declared for it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Mismatch {
    /// The SPIR-V cannot be read.
    Malformed(String),
    /// The binding tables differ (kinds or count), as `Debug` lists of both.
    Bindings { host: String, shader: String },
    /// The push-constant block sizes differ.
    PushSize { host: u32, shader: u32 },
    /// A push-constant scalar sits at another offset or has another type.
    PushMember {
        index: usize,
        host: Option<(u32, Scalar)>,
        shader: Option<(u32, Scalar)>,
    },
    /// The host specializes a constant ID the shader does not declare (or not as 32 bits).
    SpecConstant { id: u32, shader: Vec<u32> },
    /// The host sizes its dispatches for another workgroup size than the shader's.
    LocalSize { host: [u32; 3], shader: [u32; 3] },
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            Mismatch::Malformed(e) => write!(f, "bad SPIR-V: {e}"),
            Mismatch::Bindings { host, shader } => write!(
                f,
                "the host's binding table {host} does not match the shader's {shader}"
            ),
            Mismatch::PushSize { host, shader } => write!(
                f,
                "the host's push constants are {host} bytes, the shader's {shader}"
            ),
            Mismatch::PushMember {
                index,
                host,
                shader,
            } => write!(
                f,
                "push constants differ at scalar {index}: the host's is {}, the shader's {}",
                describe(host),
                describe(shader)
            ),
            Mismatch::SpecConstant { id, shader } => write!(
                f,
                "specialization constant {id} is not a 32-bit constant of the shader (its IDs: {shader:?})"
            ),
            Mismatch::LocalSize { host, shader } => write!(
                f,
                "the host's workgroup size is {host:?}, the shader's {shader:?}"
            ),
        }
    }
}

fn describe(s: &Option<(u32, Scalar)>) -> String {
    match s {
        Some((offset, scalar)) => format!("{scalar:?} at byte {offset}"),
        None => "missing".into(),
    }
}

fn scalar(t: &ScalarType) -> Result<Scalar, String> {
    match t {
        ScalarType::Float { bits: 32 } => Ok(Scalar::F32),
        ScalarType::Float { bits: 64 } => Ok(Scalar::F64),
        ScalarType::Integer {
            bits: 32,
            is_signed,
        } => Ok(if *is_signed { Scalar::I32 } else { Scalar::U32 }),
        ScalarType::Integer {
            bits: 64,
            is_signed,
        } => Ok(if *is_signed { Scalar::I64 } else { Scalar::U64 }),
        t => Err(format!("push-constant scalar {t:?} is not 32 or 64 bits")),
    }
}

/// Appends the scalars of `ty` at byte `base`.
fn flatten(ty: &Type, base: u32, out: &mut Vec<(u32, Scalar)>, depth: u32) -> Result<(), String> {
    if depth > 16 {
        return Err("push-constant type nesting too deep".into());
    }
    match ty {
        Type::Scalar(s) => out.push((base, scalar(s)?)),
        Type::Vector(v) => {
            let s = scalar(&v.scalar_ty)?;
            for i in 0..v.nscalar {
                out.push((base + i * s.size(), s));
            }
        }
        Type::Matrix(m) => {
            let s = scalar(&m.vector_ty.scalar_ty)?;
            let stride = m.stride.ok_or("a matrix without a stride")? as u32;
            if m.axis_order == Some(spirq::ty::MatrixAxisOrder::RowMajor) {
                return Err("a row-major matrix in push constants".into());
            }
            for c in 0..m.nvector {
                for r in 0..m.vector_ty.nscalar {
                    out.push((base + c * stride + r * s.size(), s));
                }
            }
        }
        Type::Array(a) => {
            let n = a.nelement.ok_or("a runtime array in push constants")?;
            let stride = a.stride.ok_or("an array without a stride")? as u32;
            for i in 0..n {
                flatten(&a.element_ty, base + i * stride, out, depth + 1)?;
            }
        }
        Type::Struct(s) => {
            for m in &s.members {
                let off = m.offset.ok_or("a struct member without an offset")? as u32;
                flatten(&m.ty, base + off, out, depth + 1)?;
            }
        }
        t => {
            return Err(format!(
                "push-constant member of type {t} is not plain data"
            ))
        }
    }
    Ok(())
}

fn access(a: AccessType) -> Access {
    match a {
        AccessType::ReadOnly => Access::Read,
        AccessType::WriteOnly => Access::Write,
        AccessType::ReadWrite => Access::ReadWrite,
    }
}

/// Reads the interface of the compute entry point `main` of `words` (a SPIR-V module).
pub fn interface(words: &[u32]) -> Result<Interface, Mismatch> {
    let bad = |e: String| Mismatch::Malformed(e);
    let entries = ReflectConfig::new()
        .spv(words)
        .ref_all_rscs(true)
        .reflect()
        .map_err(|e| bad(e.to_string()))?;
    let entry = entries
        .iter()
        .find(|e| e.exec_model == ExecutionModel::GLCompute)
        .ok_or_else(|| bad("no compute entry point".into()))?;
    let mut out = Interface {
        local_size: [1, 1, 1],
        ..Default::default()
    };
    for mode in &entry.exec_modes {
        if matches!(
            mode.exec_mode,
            ExecutionMode::LocalSize | ExecutionMode::LocalSizeId
        ) {
            for (i, c) in mode.operands.iter().take(3).enumerate() {
                out.local_size[i] = match &c.value {
                    ConstantValue::U32(v) => *v,
                    ConstantValue::S32(v) if *v > 0 => *v as u32,
                    v => return Err(bad(format!("local size {v:?} is not a u32"))),
                };
            }
        }
    }
    for var in &entry.vars {
        match var {
            Variable::Descriptor {
                desc_bind, desc_ty, ..
            } => {
                let (kind, acc) = match desc_ty {
                    DescriptorType::StorageBuffer(a) => (DescriptorKind::StorageBuffer, access(*a)),
                    DescriptorType::StorageImage(a) => (DescriptorKind::StorageImage, access(*a)),
                    DescriptorType::StorageTexelBuffer(a) => {
                        (DescriptorKind::StorageTexelBuffer, access(*a))
                    }
                    DescriptorType::UniformBuffer() => {
                        (DescriptorKind::UniformBuffer, Access::Read)
                    }
                    DescriptorType::CombinedImageSampler() => {
                        (DescriptorKind::SampledImage, Access::Read)
                    }
                    _ => (DescriptorKind::Other, Access::ReadWrite),
                };
                let (set, binding) = desc_bind.into_inner();
                match out
                    .bindings
                    .iter_mut()
                    .find(|b| b.set == set && b.binding == binding && b.kind == kind)
                {
                    Some(b) if b.access != acc => b.access = Access::ReadWrite,
                    Some(_) => {}
                    None => out.bindings.push(ReflectedBinding {
                        set,
                        binding,
                        kind,
                        access: acc,
                    }),
                }
            }
            Variable::PushConstant { ty, .. } => {
                out.push_size = ty.nbyte().unwrap_or(0) as u32;
                flatten(ty, 0, &mut out.push_scalars, 0).map_err(bad)?;
                out.push_scalars.sort_by_key(|s| s.0);
            }
            Variable::SpecConstant { spec_id, ty, .. } => {
                let size = ty.nbyte().unwrap_or(0) as u32;
                out.spec_constants.push((*spec_id, size));
            }
            _ => {}
        }
    }
    out.bindings.sort_by_key(|b| (b.set, b.binding, b.kind));
    out.spec_constants.sort();
    Ok(out)
}
