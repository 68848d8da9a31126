//! Reading glTF accessors with every byte range checked.
//!
//! The gltf crate's reader slices buffers and unwraps sparse values on the
//! assumption that the file is consistent, and a panic in the release
//! build aborts. These readers check the buffer view against its buffer,
//! the accessor's elements against its view, and sparse indices against
//! the accessor's count, and apply sparse substitution themselves.

use glam::{Mat4, Vec2, Vec3};
use gltf::accessor::{sparse::IndexType, DataType, Dimensions};

/// What is wrong with an accessor; the message names it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct AccessorError(String);

impl std::fmt::Display for AccessorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn fail<T>(acc: &gltf::Accessor, message: impl std::fmt::Display) -> Result<T, AccessorError> {
    Err(AccessorError(format!(
        "accessor {}: {message}",
        acc.index()
    )))
}

/// A VEC3 accessor (positions, normals, morph displacements): floats, or
/// the integer types KHR_mesh_quantization allows ([`read_quantized`]).
pub(crate) fn read_vec3(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<Vec3>, AccessorError> {
    read_vectors(acc, buffers, (Dimensions::Vec3, "VEC3"), Vec3::from_array)
}

/// A VEC2 accessor (`TEXCOORD_n`): floats, normalized unsigned bytes or
/// shorts mapped to [0, 1] (glTF 2.0 3.7.2.1), or the other integer types
/// KHR_mesh_quantization allows ([`read_quantized`]).
pub(crate) fn read_vec2(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<Vec2>, AccessorError> {
    read_vectors(acc, buffers, (Dimensions::Vec2, "VEC2"), Vec2::from_array)
}

/// [`read_quantized`] elements of `dims` (and its glTF name) made into
/// vectors.
fn read_vectors<const N: usize, T>(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
    (dims, name): (Dimensions, &str),
    vector: fn([f32; N]) -> T,
) -> Result<Vec<T>, AccessorError> {
    if acc.dimensions() != dims {
        return fail(
            acc,
            format!("expected {name}, found {:?}", acc.dimensions()),
        );
    }
    Ok(read_quantized::<N>(acc, buffers)?
        .into_iter()
        .map(vector)
        .collect())
}

/// `N` components an element of floats, or of signed or unsigned bytes or
/// shorts (KHR_mesh_quantization): normalized ones mapped to [0, 1]
/// (unsigned) or [-1, 1] (signed, `max(c / 127, -1)` as glTF 2.0 3.11
/// says), others taken as their integer values (the node's transform then
/// scales them, which is what a quantizing exporter writes).
fn read_quantized<const N: usize>(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<[f32; N]>, AccessorError> {
    let norm = acc.normalized();
    let signed = |c: f32, max: f32| if norm { (c / max).max(-1.0) } else { c };
    let unsigned = |c: f32, max: f32| if norm { c / max } else { c };
    let short = |b: &[u8], k: usize| [b[2 * k], b[2 * k + 1]];
    match acc.data_type() {
        DataType::F32 => read(acc, buffers, 4 * N, f32s::<N>),
        DataType::I8 => read(acc, buffers, N, |b| {
            std::array::from_fn(|k| signed(f32::from(b[k] as i8), 127.0))
        }),
        DataType::U8 => read(acc, buffers, N, |b| {
            std::array::from_fn(|k| unsigned(f32::from(b[k]), 255.0))
        }),
        DataType::I16 => read(acc, buffers, 2 * N, |b| {
            std::array::from_fn(|k| signed(f32::from(i16::from_le_bytes(short(b, k))), 32767.0))
        }),
        DataType::U16 => read(acc, buffers, 2 * N, |b| {
            std::array::from_fn(|k| unsigned(f32::from(u16::from_le_bytes(short(b, k))), 65535.0))
        }),
        DataType::U32 => fail(
            acc,
            "expected floats, bytes or shorts, found unsigned ints (not a vertex attribute type)",
        ),
    }
}

/// A `COLOR_n` accessor: VEC3 or VEC4 (alpha dropped: it is not rendered)
/// of floats or normalized unsigned bytes or shorts, linear RGB.
pub(crate) fn read_colors(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<Vec3>, AccessorError> {
    let n = match acc.dimensions() {
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 => 4,
        other => return fail(acc, format!("expected VEC3 or VEC4, found {other:?}")),
    };
    Ok(read_unorm::<3>(acc, buffers, n)?
        .into_iter()
        .map(Vec3::from_array)
        .collect())
}

/// The first `N` of the `components` of each element: floats, or
/// normalized unsigned bytes or shorts mapped to [0, 1].
fn read_unorm<const N: usize>(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
    components: usize,
) -> Result<Vec<[f32; N]>, AccessorError> {
    let normalized = acc.normalized();
    match acc.data_type() {
        DataType::F32 => read(acc, buffers, 4 * components, f32s::<N>),
        DataType::U8 if normalized => read(acc, buffers, components, |b| {
            std::array::from_fn(|k| f32::from(b[k]) / 255.0)
        }),
        DataType::U16 if normalized => read(acc, buffers, 2 * components, |b| {
            std::array::from_fn(|k| {
                f32::from(u16::from_le_bytes([b[2 * k], b[2 * k + 1]])) / 65535.0
            })
        }),
        other => fail(
            acc,
            format!(
                "expected floats or normalized unsigned bytes or shorts, found {other:?}{}",
                if normalized { "" } else { " (not normalized)" }
            ),
        ),
    }
}

/// A float MAT4 accessor (a skin's inverse bind matrices), column-major.
pub(crate) fn read_mat4(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<Mat4>, AccessorError> {
    expect_floats(acc, Dimensions::Mat4, "MAT4")?;
    read(acc, buffers, 64, |b| Mat4::from_cols_array(&f32s(b)))
}

fn expect_floats(acc: &gltf::Accessor, dims: Dimensions, name: &str) -> Result<(), AccessorError> {
    if acc.data_type() == DataType::F32 && acc.dimensions() == dims {
        return Ok(());
    }
    fail(
        acc,
        format!(
            "expected float {name}, found {:?} {:?}",
            acc.data_type(),
            acc.dimensions()
        ),
    )
}

/// `N` little-endian floats from the start of `b`.
fn f32s<const N: usize>(b: &[u8]) -> [f32; N] {
    std::array::from_fn(|k| {
        f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])
    })
}

/// An unsigned byte or short VEC4 accessor (a skin's `JOINTS_n`).
pub(crate) fn read_joints(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<[u16; 4]>, AccessorError> {
    if acc.dimensions() != Dimensions::Vec4 {
        return fail(
            acc,
            format!("joints must be VEC4, found {:?}", acc.dimensions()),
        );
    }
    match acc.data_type() {
        DataType::U8 => read(acc, buffers, 4, |b| {
            std::array::from_fn(|k| u16::from(b[k]))
        }),
        DataType::U16 => read(acc, buffers, 8, |b| {
            std::array::from_fn(|k| u16::from_le_bytes([b[2 * k], b[2 * k + 1]]))
        }),
        other => fail(
            acc,
            format!("joints must be unsigned bytes or shorts, found {other:?}"),
        ),
    }
}

/// A VEC4 of floats, or of normalized unsigned bytes or shorts (a skin's
/// `WEIGHTS_n`).
pub(crate) fn read_weights(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<[f32; 4]>, AccessorError> {
    if acc.dimensions() != Dimensions::Vec4 {
        return fail(
            acc,
            format!("weights must be VEC4, found {:?}", acc.dimensions()),
        );
    }
    let normalized = acc.normalized();
    match acc.data_type() {
        DataType::F32 => read(acc, buffers, 16, f32s),
        DataType::U8 if normalized => read(acc, buffers, 4, |b| {
            std::array::from_fn(|k| f32::from(b[k]) / 255.0)
        }),
        DataType::U16 if normalized => read(acc, buffers, 8, |b| {
            std::array::from_fn(|k| {
                f32::from(u16::from_le_bytes([b[2 * k], b[2 * k + 1]])) / 65535.0
            })
        }),
        other => fail(
            acc,
            format!(
                "weights must be floats or normalized unsigned bytes or shorts, found {other:?}"
            ),
        ),
    }
}

/// An unsigned SCALAR accessor (vertex indices).
pub(crate) fn read_indices(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
) -> Result<Vec<u32>, AccessorError> {
    if acc.dimensions() != Dimensions::Scalar {
        return fail(
            acc,
            format!("indices must be SCALAR, found {:?}", acc.dimensions()),
        );
    }
    match acc.data_type() {
        DataType::U8 => read(acc, buffers, 1, |b| u32::from(b[0])),
        DataType::U16 => read(acc, buffers, 2, |b| {
            u32::from(u16::from_le_bytes([b[0], b[1]]))
        }),
        DataType::U32 => read(acc, buffers, 4, |b| {
            u32::from_le_bytes([b[0], b[1], b[2], b[3]])
        }),
        other => fail(
            acc,
            format!("indices must be unsigned integers, found {other:?}"),
        ),
    }
}

/// The bytes of a buffer view.
fn view_bytes<'a>(
    acc: &gltf::Accessor,
    view: &gltf::buffer::View,
    buffers: &[&'a [u8]],
) -> Result<&'a [u8], AccessorError> {
    let buffer = view.buffer().index();
    let Some(data) = buffers.get(buffer) else {
        return fail(acc, format!("buffer {buffer} is missing"));
    };
    let (start, len) = (view.offset(), view.length());
    match start.checked_add(len).and_then(|end| data.get(start..end)) {
        Some(bytes) => Ok(bytes),
        None => fail(
            acc,
            format!(
                "bufferView {} (bytes {start}..{}) lies outside buffer {buffer} ({} bytes)",
                view.index(),
                start.saturating_add(len),
                data.len()
            ),
        ),
    }
}

/// Byte offset of element `i` of `count`, checked against `len`: the last
/// element must end inside the view.
fn check_span(
    acc: &gltf::Accessor,
    what: &str,
    offset: usize,
    stride: usize,
    elem: usize,
    count: usize,
    len: usize,
) -> Result<(), AccessorError> {
    if count == 0 {
        return Ok(());
    }
    let end = (count - 1)
        .checked_mul(stride)
        .and_then(|x| x.checked_add(offset))
        .and_then(|x| x.checked_add(elem));
    match end {
        Some(end) if end <= len => Ok(()),
        _ => fail(
            acc,
            format!("{what}: {count} elements of {elem} bytes (stride {stride}) from byte {offset} overrun its {len}-byte bufferView"),
        ),
    }
}

/// Elements an accessor without a bufferView may have.
const MAX_VIEWLESS_COUNT: usize = 1 << 24;

fn read<T: Copy>(
    acc: &gltf::Accessor,
    buffers: &[&[u8]],
    elem: usize,
    decode: impl Fn(&[u8]) -> T,
) -> Result<Vec<T>, AccessorError> {
    let count = acc.count();
    let mut out = match acc.view() {
        Some(view) => {
            let bytes = view_bytes(acc, &view, buffers)?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return fail(
                    acc,
                    format!("byteStride {stride} is smaller than an element ({elem} bytes)"),
                );
            }
            check_span(acc, "data", acc.offset(), stride, elem, count, bytes.len())?;
            (0..count)
                .map(|i| decode(&bytes[acc.offset() + i * stride..][..elem]))
                .collect()
        }
        // No view: all zeros, unless sparse values replace some. The count
        // is then backed by no bytes at all, so cap it before allocating.
        None if count > MAX_VIEWLESS_COUNT => {
            return fail(
                acc,
                format!("{count} elements without a bufferView is implausibly many"),
            );
        }
        None => vec![decode(&[0u8; 64][..elem]); count],
    };
    if let Some(sparse) = acc.sparse() {
        apply_sparse(acc, &sparse, buffers, elem, &decode, &mut out)?;
    }
    Ok(out)
}

fn apply_sparse<T>(
    acc: &gltf::Accessor,
    sparse: &gltf::accessor::sparse::Sparse,
    buffers: &[&[u8]],
    elem: usize,
    decode: &impl Fn(&[u8]) -> T,
    out: &mut [T],
) -> Result<(), AccessorError> {
    let n = sparse.count();
    let indices = sparse.indices();
    let index_size = match indices.index_type() {
        IndexType::U8 => 1,
        IndexType::U16 => 2,
        IndexType::U32 => 4,
    };
    let index_bytes = view_bytes(acc, &indices.view(), buffers)?;
    check_span(
        acc,
        "sparse indices",
        indices.offset(),
        index_size,
        index_size,
        n,
        index_bytes.len(),
    )?;
    let values = sparse.values();
    let value_bytes = view_bytes(acc, &values.view(), buffers)?;
    check_span(
        acc,
        "sparse values",
        values.offset(),
        elem,
        elem,
        n,
        value_bytes.len(),
    )?;
    for k in 0..n {
        let b = &index_bytes[indices.offset() + k * index_size..][..index_size];
        let i = match index_size {
            1 => usize::from(b[0]),
            2 => usize::from(u16::from_le_bytes([b[0], b[1]])),
            _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
        };
        let Some(slot) = out.get_mut(i) else {
            return fail(
                acc,
                format!("sparse index {i} is out of range ({} elements)", out.len()),
            );
        };
        *slot = decode(&value_bytes[values.offset() + k * elem..][..elem]);
    }
    Ok(())
}
