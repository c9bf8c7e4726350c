//! A small SPIR-V reader: the descriptor bindings and the push-constant block size of a
//! compute module, so that a kernel's binding table is checked against its shader.

use std::collections::HashMap;

/// What a descriptor binding is, as the shader declares it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DescriptorKind {
    StorageBuffer,
    StorageImage,
    StorageTexelBuffer,
    Other,
}

/// The interface of a SPIR-V compute module.
#[derive(Debug, Default)]
pub struct Interface {
    /// (set, binding, kind), sorted; variables that alias one binding with the same kind (a
    /// buffer read as `uint[]` and as `uvec4[]`) count once.
    pub bindings: Vec<(u32, u32, DescriptorKind)>,
    /// Size in bytes of the push-constant block (0 when none).
    pub push_constant_size: u32,
}

const OP_TYPE_INT: u32 = 21;
const OP_TYPE_FLOAT: u32 = 22;
const OP_TYPE_VECTOR: u32 = 23;
const OP_TYPE_MATRIX: u32 = 24;
const OP_TYPE_IMAGE: u32 = 25;
const OP_TYPE_ARRAY: u32 = 28;
const OP_TYPE_STRUCT: u32 = 30;
const OP_TYPE_POINTER: u32 = 32;
const OP_CONSTANT: u32 = 43;
const OP_VARIABLE: u32 = 59;
const OP_DECORATE: u32 = 71;
const OP_MEMBER_DECORATE: u32 = 72;
const DEC_BLOCK: u32 = 2;
const DEC_BUFFER_BLOCK: u32 = 3;
const DEC_BINDING: u32 = 33;
const DEC_SET: u32 = 34;
const DEC_OFFSET: u32 = 35;
const SC_UNIFORM_CONSTANT: u32 = 0;
const SC_UNIFORM: u32 = 2;
const SC_PUSH_CONSTANT: u32 = 9;
const SC_STORAGE_BUFFER: u32 = 12;

#[derive(Clone, Debug)]
enum Type {
    Scalar(u32),
    Vector(u32, u32),
    Matrix(u32, u32),
    Array(u32, u32),
    Struct(Vec<u32>),
    /// An image type; `buffer` when its Dim is Buffer (a texel buffer).
    Image {
        buffer: bool,
    },
    /// A pointer to the type with this id.
    Pointer(u32),
}

/// Reads the interface of `words` (a SPIR-V module). Errors name what is malformed.
pub fn interface(words: &[u32]) -> Result<Interface, String> {
    if words.len() < 5 || words[0] != 0x0723_0203 {
        return Err("not a SPIR-V module (bad magic)".into());
    }
    let mut types: HashMap<u32, Type> = HashMap::new();
    let mut constants: HashMap<u32, u32> = HashMap::new();
    let mut sets: HashMap<u32, u32> = HashMap::new();
    let mut bindings: HashMap<u32, u32> = HashMap::new();
    let mut buffer_block: HashMap<u32, bool> = HashMap::new();
    let mut offsets: HashMap<(u32, u32), u32> = HashMap::new();
    let mut variables: Vec<(u32, u32, u32)> = Vec::new(); // (id, pointer type, storage class)
    let mut i = 5;
    while i < words.len() {
        let count = (words[i] >> 16) as usize;
        let op = words[i] & 0xffff;
        if count == 0 || i + count > words.len() {
            return Err(format!("truncated instruction at word {i}"));
        }
        let w = &words[i..i + count];
        match op {
            OP_TYPE_INT | OP_TYPE_FLOAT => {
                types.insert(w[1], Type::Scalar(w[2] / 8));
            }
            OP_TYPE_VECTOR => {
                types.insert(w[1], Type::Vector(w[2], w[3]));
            }
            OP_TYPE_MATRIX => {
                types.insert(w[1], Type::Matrix(w[2], w[3]));
            }
            OP_TYPE_IMAGE => {
                // Dim is word 3; 5 = Buffer (a texel buffer).
                types.insert(w[1], Type::Image { buffer: w[3] == 5 });
            }
            OP_TYPE_ARRAY => {
                types.insert(w[1], Type::Array(w[2], w[3]));
            }
            OP_TYPE_STRUCT => {
                types.insert(w[1], Type::Struct(w[2..].to_vec()));
            }
            OP_TYPE_POINTER => {
                types.insert(w[1], Type::Pointer(w[3]));
            }
            OP_CONSTANT if count >= 4 => {
                constants.insert(w[2], w[3]);
            }
            OP_VARIABLE => variables.push((w[2], w[1], w[3])),
            OP_DECORATE if count >= 3 => match w[2] {
                DEC_SET => {
                    sets.insert(w[1], w[3]);
                }
                DEC_BINDING => {
                    bindings.insert(w[1], w[3]);
                }
                DEC_BUFFER_BLOCK => {
                    buffer_block.insert(w[1], true);
                }
                DEC_BLOCK => {
                    buffer_block.entry(w[1]).or_insert(false);
                }
                _ => {}
            },
            OP_MEMBER_DECORATE if count >= 5 && w[3] == DEC_OFFSET => {
                offsets.insert((w[1], w[2]), w[4]);
            }
            _ => {}
        }
        i += count;
    }
    let size_of =
        |id: u32| -> Result<u32, String> { type_size(id, &types, &constants, &offsets, 0) };
    let mut out = Interface::default();
    for (id, ptr, class) in variables {
        let pointee = match types.get(&ptr) {
            Some(Type::Pointer(t)) => *t,
            _ => continue,
        };
        match class {
            SC_PUSH_CONSTANT => out.push_constant_size = size_of(pointee)?,
            SC_STORAGE_BUFFER | SC_UNIFORM | SC_UNIFORM_CONSTANT => {
                let (Some(&set), Some(&binding)) = (sets.get(&id), bindings.get(&id)) else {
                    continue;
                };
                let kind = match (class, types.get(&pointee)) {
                    (SC_STORAGE_BUFFER, _) => DescriptorKind::StorageBuffer,
                    (SC_UNIFORM, _) if buffer_block.get(&pointee) == Some(&true) => {
                        DescriptorKind::StorageBuffer
                    }
                    (SC_UNIFORM_CONSTANT, Some(Type::Image { buffer: false })) => {
                        DescriptorKind::StorageImage
                    }
                    (SC_UNIFORM_CONSTANT, Some(Type::Image { buffer: true })) => {
                        DescriptorKind::StorageTexelBuffer
                    }
                    _ => DescriptorKind::Other,
                };
                out.bindings.push((set, binding, kind));
            }
            _ => {}
        }
    }
    out.bindings.sort();
    out.bindings.dedup();
    Ok(out)
}

fn type_size(
    id: u32,
    types: &HashMap<u32, Type>,
    constants: &HashMap<u32, u32>,
    offsets: &HashMap<(u32, u32), u32>,
    depth: u32,
) -> Result<u32, String> {
    if depth > 16 {
        return Err("type nesting too deep".into());
    }
    let recurse = |t: u32| type_size(t, types, constants, offsets, depth + 1);
    match types.get(&id) {
        Some(Type::Scalar(bytes)) => Ok(*bytes),
        Some(Type::Vector(t, n)) => Ok(recurse(*t)? * n),
        Some(Type::Matrix(col, n)) => Ok(recurse(*col)? * n),
        Some(Type::Array(t, len)) => {
            let n = constants.get(len).ok_or("array length is not a constant")?;
            // std430 arrays of scalars and vec4s pack; other strides are not used in push blocks.
            Ok(recurse(*t)? * n)
        }
        Some(Type::Struct(members)) => {
            let mut end = 0;
            for (m, t) in members.iter().enumerate() {
                let off = offsets.get(&(id, m as u32)).copied().unwrap_or(0);
                end = end.max(off + recurse(*t)?);
            }
            Ok(end)
        }
        _ => Err(format!("cannot size type %{id}")),
    }
}
