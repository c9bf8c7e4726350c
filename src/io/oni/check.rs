//! Checks an `.oni` recording's records before OpenNI2 sees the file. OpenNI2's file player
//! trusts them: a property record whose name holds one changed byte crashed the process
//! (SIGSEGV in libOniFile while the device opens), and a changed byte in a video-mode
//! property gave colour frames of size 0.
//!
//! The layout (OpenNI's recorder, `DataRecords.h`; little-endian, packed):
//! - the file header, 24 bytes: magic `NI10`, version (u8 major, u8 minor, u16 maintenance,
//!   u32 build), the largest timestamp (u64), the largest node id (u32);
//! - then records to the end of the file, each a 28-byte header (magic `NIR\0`, u32 type,
//!   u32 node id, u32 fields size including this header, u32 payload size, u64 undo
//!   position), its fields, then its payload.
//! - Property records (int, real, string, general) hold a name (u32 length including its NUL,
//!   then the bytes) and a value (u32 size, then the bytes), and nothing else; int and real
//!   values are 8 bytes. Node-added records start with the node's name, likewise.
//!
//! Every record must be of a known type and lie within the file, names must be printable
//! ASCII ending in one NUL, sizes must add up exactly, and nothing may follow the end record.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::error::{Error, Result};

const FILE_HEADER: usize = 24;
const RECORD_HEADER: usize = 28;
/// The largest fields block read (the payloads, frames among them, are skipped, not read).
const MAX_FIELDS: usize = 1 << 20;

const NODE_ADDED_1_0_0_4: u32 = 0x02;
const INT_PROPERTY: u32 = 0x03;
const REAL_PROPERTY: u32 = 0x04;
const STRING_PROPERTY: u32 = 0x05;
const GENERAL_PROPERTY: u32 = 0x06;
const NODE_REMOVED: u32 = 0x07;
const NODE_DATA_BEGIN: u32 = 0x08;
const NODE_STATE_READY: u32 = 0x09;
const NEW_DATA: u32 = 0x0a;
const END: u32 = 0x0b;
const NODE_ADDED_1_0_0_5: u32 = 0x0c;
const NODE_ADDED: u32 = 0x0d;
const SEEK_TABLE: u32 = 0x0e;

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// A name in a record's fields at `at`: its u32 length (with the NUL), then the bytes.
/// Returns the offset after it.
fn name_at(fields: &[u8], at: usize, what: &str) -> std::result::Result<usize, String> {
    let len =
        u32_at(fields, at).ok_or(format!("{what} name length lies beyond the record"))? as usize;
    let bytes = fields
        .get(at + 4..(at + 4).saturating_add(len))
        .ok_or(format!("{what} name of {len} bytes lies beyond the record"))?;
    match bytes.split_last() {
        Some((0, text)) if !text.is_empty() && text.iter().all(|c| (0x20..0x7f).contains(c)) => {
            Ok(at + 4 + len)
        }
        _ => Err(format!(
            "{what} name {:?} is not printable ASCII ending in one NUL",
            String::from_utf8_lossy(bytes)
        )),
    }
}

/// Checks one record's fields (after its header) by its type.
fn check_fields(kind: u32, fields: &[u8]) -> std::result::Result<(), String> {
    match kind {
        INT_PROPERTY | REAL_PROPERTY | STRING_PROPERTY | GENERAL_PROPERTY => {
            let at = name_at(fields, 0, "property")?;
            let size =
                u32_at(fields, at).ok_or("property value size lies beyond the record")? as usize;
            if (kind == INT_PROPERTY || kind == REAL_PROPERTY) && size != 8 {
                return Err(format!("number property of {size} bytes, expected 8"));
            }
            if at + 4 + size != fields.len() {
                return Err(format!(
                    "property of {} bytes with a value of {size} bytes: the sizes do not add up",
                    fields.len()
                ));
            }
            Ok(())
        }
        NODE_ADDED_1_0_0_4 | NODE_ADDED_1_0_0_5 | NODE_ADDED => {
            name_at(fields, 0, "node").map(|_| ())
        }
        NODE_REMOVED | NODE_DATA_BEGIN | NODE_STATE_READY | NEW_DATA | END | SEEK_TABLE => Ok(()),
        other => Err(format!("unknown record type {other}")),
    }
}

/// Checks the records of the recording at `path` (see the module comment). Errors:
/// [`Error::File`] naming `path`, the record's byte offset and what is wrong.
pub fn check_recording(path: &Path) -> Result<()> {
    let bad = |what: String| {
        Error::file(
            path,
            format!("cannot be played as an OpenNI recording (corrupt or truncated?): {what}"),
        )
    };
    let io = |e: std::io::Error| Error::file(path, format!("cannot read: {e}"));
    let mut file = crate::io::files::open_regular(path)?;
    let len = file.metadata().map_err(io)?.len();
    let mut header = [0u8; FILE_HEADER];
    if len < FILE_HEADER as u64 {
        return Err(bad(format!("{len} bytes, shorter than the file header")));
    }
    file.read_exact(&mut header).map_err(io)?;
    if &header[..4] != b"NI10" {
        return Err(bad("no NI10 file header".to_string()));
    }
    let max_node = u32_at(&header, 20).unwrap_or(0);
    let mut pos = FILE_HEADER as u64;
    let mut fields = Vec::new();
    while pos < len {
        let at = |what: String| bad(format!("the record at byte {pos}: {what}"));
        if len - pos < RECORD_HEADER as u64 {
            return Err(at(format!(
                "{} bytes left, shorter than a record header",
                len - pos
            )));
        }
        let mut h = [0u8; RECORD_HEADER];
        file.seek(SeekFrom::Start(pos)).map_err(io)?;
        file.read_exact(&mut h).map_err(io)?;
        if &h[..4] != b"NIR\0" {
            return Err(at("no NIR record header".to_string()));
        }
        let field = |i: usize| u32_at(&h, 4 * i).unwrap_or(0);
        let (kind, node, fields_size, payload) = (field(1), field(2), field(3), field(4));
        if kind != END && node > max_node {
            return Err(at(format!(
                "node {node}, but the file header says at most {max_node}"
            )));
        }
        let fields_size = fields_size as usize;
        if fields_size < RECORD_HEADER || fields_size - RECORD_HEADER > MAX_FIELDS {
            return Err(at(format!(
                "fields of {fields_size} bytes, expected {RECORD_HEADER} to {}",
                RECORD_HEADER + MAX_FIELDS
            )));
        }
        let end = pos + fields_size as u64 + u64::from(payload);
        if end > len {
            return Err(at(format!(
                "it ends at byte {end}, beyond the file's {len} bytes"
            )));
        }
        fields.resize(fields_size - RECORD_HEADER, 0);
        file.read_exact(&mut fields).map_err(io)?;
        check_fields(kind, &fields).map_err(at)?;
        if kind == END && end != len {
            return Err(at(format!(
                "the end record is followed by {} more bytes",
                len - end
            )));
        }
        pos = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn property_fields_must_add_up_and_be_named_in_ascii() {
        let mut gain = 5u32.to_le_bytes().to_vec();
        gain.extend_from_slice(b"Gain\0");
        gain.extend_from_slice(&8u32.to_le_bytes());
        gain.extend_from_slice(&30u64.to_le_bytes());
        assert_eq!(check_fields(INT_PROPERTY, &gain), Ok(()));
        let mut bad = gain.clone();
        bad[6] = 0xf2;
        assert!(check_fields(INT_PROPERTY, &bad).is_err());
        let mut short = gain.clone();
        short.pop();
        assert!(check_fields(INT_PROPERTY, &short).is_err());
        assert!(check_fields(REAL_PROPERTY, &gain).is_ok());
        assert!(check_fields(0x42, &gain).is_err());
        assert!(check_fields(NODE_ADDED, &gain).is_ok());
        assert!(check_fields(NODE_ADDED, &[]).is_err());
    }
}
