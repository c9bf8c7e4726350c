//! `--input`: which source, and opening it.

use std::path::PathBuf;
use std::sync::Arc;

use crate::camera::Intrinsics;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::io::synthetic::SyntheticSource;
use crate::io::tum::TumSource;
use crate::io::FrameSource;

/// Where frames come from (`--input`).
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// The built-in synthetic room.
    Synthetic,
    /// A TUM RGB-D folder.
    Tum(PathBuf),
    /// An OpenNI recording.
    Oni(PathBuf),
    /// A live OpenNI2 sensor: the first, or the one with this URI.
    OpenNi(Option<String>),
}

impl std::str::FromStr for Input {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let expected = "expected synthetic, tum:DIR, oni:FILE, openni or openni:URI";
        match s.split_once(':') {
            None if s == "synthetic" => Ok(Input::Synthetic),
            None if s == "openni" => Ok(Input::OpenNi(None)),
            Some(("tum", dir)) if !dir.is_empty() => Ok(Input::Tum(dir.into())),
            Some(("oni", file)) if !file.is_empty() => Ok(Input::Oni(file.into())),
            Some(("openni", uri)) => Ok(Input::OpenNi(
                Some(uri.to_string()).filter(|u| !u.is_empty()),
            )),
            _ => Err(format!("'{s}': {expected}")),
        }
    }
}

/// Opens an OpenNI2 source (`oni:FILE` or `openni[:URI]`), which needs no GPU.
pub fn open_openni(input: &Input, intrinsics: Option<Intrinsics>) -> Result<Box<dyn FrameSource>> {
    match input {
        #[cfg(feature = "openni")]
        Input::Oni(file) => Ok(Box::new(crate::io::oni::OniSource::open_file(
            file, intrinsics,
        )?)),
        #[cfg(feature = "openni")]
        Input::OpenNi(uri) => Ok(Box::new(crate::io::oni::OniSource::open_live(
            uri.as_deref(),
            intrinsics,
        )?)),
        #[cfg(not(feature = "openni"))]
        Input::Oni(_) | Input::OpenNi(_) => {
            let _ = intrinsics;
            Err(Error::input("--input oni:/openni: this build has no OpenNI2 support (it was built with --no-default-features)"))
        }
        _ => Err(Error::input(
            "expected an OpenNI2 input: openni, openni:URI or oni:FILE",
        )),
    }
}

/// Opens the frame source for `input`. `intrinsics` is the user's `--intrinsics`.
pub fn open_source(
    ctx: &Arc<Context>,
    input: &Input,
    config: &Config,
    intrinsics: Option<Intrinsics>,
) -> Result<Box<dyn FrameSource>> {
    let source: Box<dyn FrameSource> = match input {
        Input::Synthetic => Box::new(SyntheticSource::new(ctx, &config.synthetic, intrinsics)?),
        Input::Tum(dir) => Box::new(TumSource::open(dir, &config.source, intrinsics)?),
        Input::Oni(_) | Input::OpenNi(_) => open_openni(input, intrinsics)?,
    };
    let (lens, from) = config.source.colour_lens(source.colour_distortion());
    if let Some(d) = lens {
        let (w, h) = source.size();
        d.check(&source.intrinsics(), w, h).map_err(|e| {
            Error::input(format!(
                "the colour lens distortion from {from} cannot be undone: {e}"
            ))
        })?;
        log::info!(
            "colour lens distortion from {from}: k1 {} k2 {} p1 {} p2 {} k3 {}",
            d.k1,
            d.k2,
            d.p1,
            d.p2,
            d.k3
        );
    }
    Ok(source)
}

impl std::fmt::Display for Input {
    /// The `--input` text that gives this input.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Input::Synthetic => write!(f, "synthetic"),
            Input::Tum(dir) => write!(f, "tum:{}", dir.display()),
            Input::Oni(file) => write!(f, "oni:{}", file.display()),
            Input::OpenNi(None) => write!(f, "openni"),
            Input::OpenNi(Some(uri)) => write!(f, "openni:{uri}"),
        }
    }
}
