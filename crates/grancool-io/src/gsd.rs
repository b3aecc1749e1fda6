//! GSD, HOOMD-blue's trajectory format (read by OVITO, VMD's plugin and the
//! `gsd` Python package): a writer of the GSD file layer 2.0 with the
//! `hoomd` schema 1.4, from its documented layout. A 256-byte header
//! (magic, where the index and the name list are, the versions, the
//! application and schema names), then the data chunks, the index (one
//! 32-byte entry a chunk: frame, N, location, M, name id, type, flags;
//! sorted by frame, then name id) and the name list (null-terminated
//! names, padded with zeros to a multiple of 64 bytes). Little-endian.

use std::io::Write as _;
use std::path::Path;

use crate::{FileError, atomic_write};

const MAGIC: u64 = 0x65DF_65DF_65DF_65DF;
const fn version(major: u32, minor: u32) -> u32 {
    (major << 16) | minor
}

/// One chunk's values, with their GSD type.
#[derive(Debug, Clone, PartialEq)]
pub enum GsdData {
    U8(Vec<u8>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl GsdData {
    fn len(&self) -> usize {
        match self {
            Self::U8(v) => v.len(),
            Self::U32(v) => v.len(),
            Self::U64(v) => v.len(),
            Self::I32(v) => v.len(),
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
        }
    }

    /// The GSD type code.
    fn code(&self) -> u8 {
        match self {
            Self::U8(_) => 1,
            Self::U32(_) => 3,
            Self::U64(_) => 4,
            Self::I32(_) => 7,
            Self::F32(_) => 9,
            Self::F64(_) => 10,
        }
    }

    fn bytes(&self, out: &mut Vec<u8>) {
        match self {
            Self::U8(v) => out.extend_from_slice(v),
            Self::U32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Self::U64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Self::I32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Self::F32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Self::F64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        }
    }
}

/// A named N x M array of one frame (`particles/position`: N particles, M = 3).
#[derive(Debug, Clone, PartialEq)]
pub struct GsdChunk {
    pub name: String,
    /// Values a row.
    pub m: u32,
    pub data: GsdData,
}

/// The file's bytes: each frame's chunks, in the same order every frame.
pub fn gsd_bytes(application: &str, frames: &[Vec<GsdChunk>]) -> Result<Vec<u8>, String> {
    let mut out = vec![0u8; 256];
    let mut names: Vec<String> = Vec::new();
    // (frame, N, location, M, id, type)
    let mut index: Vec<(u64, u64, u64, u32, u16, u8)> = Vec::new();
    for (f, chunks) in frames.iter().enumerate() {
        if chunks.is_empty() {
            return Err(format!("frame {f} has no chunk"));
        }
        for c in chunks {
            if c.name.is_empty() || c.name.len() > 63 || c.name.contains('\0') {
                return Err(format!("chunk name {:?}: 1 to 63 bytes, no NUL", c.name));
            }
            if c.m == 0 || c.data.len() % c.m as usize != 0 {
                return Err(format!(
                    "{}: {} values are not rows of {}",
                    c.name,
                    c.data.len(),
                    c.m
                ));
            }
            let id = names.iter().position(|n| *n == c.name).unwrap_or_else(|| {
                names.push(c.name.clone());
                names.len() - 1
            });
            let id = u16::try_from(id).map_err(|_| "more than 65535 chunk names".to_string())?;
            index.push((
                f as u64,
                (c.data.len() / c.m as usize) as u64,
                out.len() as u64,
                c.m,
                id,
                c.data.code(),
            ));
            c.data.bytes(&mut out);
        }
    }
    // Sorted by frame, then name id (how the reader searches it).
    index.sort_by_key(|e| (e.0, e.4));
    let index_location = out.len() as u64;
    for &(frame, n, location, m, id, code) in &index {
        out.extend(frame.to_le_bytes());
        out.extend(n.to_le_bytes());
        out.extend(location.to_le_bytes());
        out.extend(m.to_le_bytes());
        out.extend(id.to_le_bytes());
        out.push(code);
        out.push(0);
    }
    let namelist_location = out.len() as u64;
    let mut list: Vec<u8> = Vec::new();
    for n in &names {
        list.extend(n.as_bytes());
        list.push(0);
    }
    // An empty name ends the list, and the block ends in a NUL.
    let blocks = (list.len() + 1).div_ceil(64);
    list.resize(blocks * 64, 0);
    out.extend(&list);
    let mut h: Vec<u8> = Vec::with_capacity(256);
    h.extend(MAGIC.to_le_bytes());
    h.extend(index_location.to_le_bytes());
    h.extend((index.len() as u64).to_le_bytes());
    h.extend(namelist_location.to_le_bytes());
    h.extend((blocks as u64).to_le_bytes());
    h.extend(version(1, 4).to_le_bytes());
    h.extend(version(2, 0).to_le_bytes());
    for (text, size) in [(application, 64), ("hoomd", 64)] {
        let mut b = text.as_bytes()[..text.len().min(size - 1)].to_vec();
        b.resize(size, 0);
        h.extend(b);
    }
    h.resize(256, 0);
    out[..256].copy_from_slice(&h);
    Ok(out)
}

/// Writes [`gsd_bytes`] at a temporary name renamed into place.
pub fn write_gsd(
    path: &Path,
    application: &str,
    frames: &[Vec<GsdChunk>],
) -> Result<(), FileError> {
    let bytes = gsd_bytes(application, frames).map_err(|e| FileError::new(path, e))?;
    atomic_write(path, |mut w| w.write_all(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u64_at(b: &[u8], at: usize) -> u64 {
        u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    }

    /// The header points at an index whose entries find each chunk's
    /// values, and at the name list; the layout's sizes are the format's.
    #[test]
    fn the_header_and_index_find_every_chunk() {
        let frame = |k: u64| {
            vec![
                GsdChunk {
                    name: "configuration/step".into(),
                    m: 1,
                    data: GsdData::U64(vec![10 * k]),
                },
                GsdChunk {
                    name: "particles/position".into(),
                    m: 3,
                    data: GsdData::F32(vec![k as f32, 1.5, -2.0, 0.25, 0.5, 0.75]),
                },
            ]
        };
        let b = gsd_bytes("test", &[frame(0), frame(1)]).unwrap();
        assert_eq!(u64_at(&b, 0), MAGIC);
        let (index, entries, names, blocks) = (
            u64_at(&b, 8) as usize,
            u64_at(&b, 16),
            u64_at(&b, 24) as usize,
            u64_at(&b, 32),
        );
        assert_eq!(entries, 4);
        assert_eq!(names, index + 4 * 32);
        assert_eq!(b.len(), names + 64 * blocks as usize);
        let list = &b[names..];
        assert!(list.starts_with(b"configuration/step\0particles/position\0\0"));
        // Frame 1's positions: the fourth entry.
        let e = &b[index + 3 * 32..index + 4 * 32];
        assert_eq!(u64_at(e, 0), 1);
        assert_eq!(u64_at(e, 8), 2);
        assert_eq!(u32::from_le_bytes(e[24..28].try_into().unwrap()), 3);
        assert_eq!((e[28], e[30], e[31]), (1, 9, 0));
        let at = u64_at(e, 16) as usize;
        let x = f32::from_le_bytes(b[at..at + 4].try_into().unwrap());
        assert_eq!(x, 1.0);
        assert!(gsd_bytes("x", &[vec![]]).is_err());
    }
}
