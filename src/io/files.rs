//! Reading input files safely: regular files only (a FIFO would block, a device such as
//! `/dev/zero` never ends), each kind with a size cap, and images with a size cap checked in
//! their header before any pixel is decoded.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// The largest list or text file read (rgb.txt, depth.txt, trajectories), in bytes.
pub const MAX_LIST_BYTES: u64 = 256 << 20;
/// The largest small text file read (a config, intrinsics.txt), in bytes.
pub const MAX_SMALL_BYTES: u64 = 1 << 20;
/// The largest image file read, in bytes.
pub const MAX_IMAGE_BYTES: u64 = 256 << 20;
/// The largest input image side, in pixels (as the synthetic source's).
pub const MAX_IMAGE_SIDE: u32 = 4096;

/// Opens `path` for reading if it is a regular file (checked before opening, so that a FIFO
/// never blocks, and again on the open file).
pub fn open_regular(path: &Path) -> Result<File> {
    let not_regular = || {
        Error::file(
            path,
            "is not a regular file (a folder, FIFO or device); expected a file",
        )
    };
    let meta =
        std::fs::metadata(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(not_regular());
    }
    let file = File::open(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    match file.metadata() {
        Ok(m) if m.is_file() => Ok(file),
        Ok(_) => Err(not_regular()),
        Err(e) => Err(Error::file(path, format!("cannot read: {e}"))),
    }
}

/// The bytes of the regular file `path`, of at most `cap` bytes (`what` names the kind of
/// file in the error).
pub fn read_bytes(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>> {
    let file = open_regular(path)?;
    let too_big = |n: u64| {
        Error::file(
            path,
            format!("is {n} bytes, more than the {cap} accepted for {what}"),
        )
    };
    let len = file
        .metadata()
        .map_err(|e| Error::file(path, format!("cannot read: {e}")))?
        .len();
    if len > cap {
        return Err(too_big(len));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(cap + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::file(path, format!("cannot read {what}: {e}")))?;
    if bytes.len() as u64 > cap {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// The text (UTF-8) of the regular file `path`, of at most `cap` bytes.
pub fn read_text(path: &Path, cap: u64, what: &str) -> Result<String> {
    String::from_utf8(read_bytes(path, cap, what)?)
        .map_err(|_| Error::file(path, format!("cannot read {what}: not UTF-8 text")))
}

/// Decodes the image file `path` (PNG or JPEG, by its contents), refusing one larger than
/// [`MAX_IMAGE_SIDE`] a side from its header, before any pixel is decoded. `what` names the
/// kind of image in errors ("depth PNG").
pub fn read_image(path: &Path, what: &str) -> Result<image::DynamicImage> {
    let bytes = read_bytes(path, MAX_IMAGE_BYTES, what)?;
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| Error::file(path, format!("cannot read {what}: {e}")))
    };
    let (w, h) = reader()?
        .into_dimensions()
        .map_err(|e| Error::file(path, format!("cannot read {what}: {e}")))?;
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(Error::file(
            path,
            format!("{what} is {w}x{h}; expected at most {MAX_IMAGE_SIDE} pixels a side"),
        ));
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    let mut r = reader()?;
    r.limits(limits);
    r.decode()
        .map_err(|e| Error::file(path, format!("cannot read {what}: {e}")))
}

/// Whether `file`, a path from a TUM list, stays inside its folder: relative, with no `..`.
pub fn stays_inside(file: &Path) -> bool {
    file.components().all(|c| {
        matches!(
            c,
            std::path::Component::Normal(_) | std::path::Component::CurDir
        )
    })
}
