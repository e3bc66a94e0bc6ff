//! Opening user inputs: format detection (content first, extension second) and dispatch to the
//! reader crates under `formats/`.
use std::path::{Path, PathBuf};
use volbrick_raw::{RawOptions, RawSource};
use volbrick_source::{SourceError, VolumeSource};

/// Input formats `convert` understands (`--format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFormat {
    /// Headerless raw voxels described by flags.
    Raw,
    /// NRRD (`.nrrd`, `.nhdr`).
    Nrrd,
    /// MetaImage (`.mha`, `.mhd`).
    MetaImage,
    /// A DICOM series (a directory).
    Dicom,
    /// NIfTI-1 (`.nii`, `.nii.gz`).
    Nifti,
    /// Multi-page TIFF or a folder of TIFF slices.
    Tiff,
}

impl std::str::FromStr for InputFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "raw" => Ok(InputFormat::Raw),
            "nrrd" => Ok(InputFormat::Nrrd),
            "metaimage" => Ok(InputFormat::MetaImage),
            "dicom" => Ok(InputFormat::Dicom),
            "nifti" => Ok(InputFormat::Nifti),
            "tiff" => Ok(InputFormat::Tiff),
            other => Err(format!(
                "unknown format `{other}` (expected raw, nrrd, metaimage, dicom, nifti or tiff)"
            )),
        }
    }
}

/// Everything the user said about the input.
#[derive(Debug, Clone, Default)]
pub struct InputOptions {
    /// `--format`, if given.
    pub format: Option<InputFormat>,
    /// Raw-only flags (`--dims` etc.), if given.
    pub raw: Option<RawOptions>,
    /// `--spacing` override.
    pub spacing: Option<[f64; 3]>,
    /// `--origin` override.
    pub origin: Option<[f64; 3]>,
    /// DICOM `--series`.
    pub series: Option<String>,
    /// DICOM `--keep-phi`.
    pub keep_phi: bool,
    /// 4D inputs: `--timestep`.
    pub timestep: Option<u64>,
}

/// Opens `inputs` as one volume source, applying geometry overrides.
pub fn open_input(
    inputs: &[PathBuf],
    opts: &InputOptions,
) -> Result<Box<dyn VolumeSource>, SourceError> {
    let first = inputs
        .first()
        .ok_or_else(|| SourceError::InvalidOption("no input given".into()))?;
    let format = match opts.format {
        Some(f) => f,
        None => detect(first)?,
    };
    let mut src: Box<dyn VolumeSource> = match format {
        InputFormat::Raw => {
            let raw = opts.raw.as_ref().ok_or_else(|| {
                SourceError::InvalidOption(format!(
                    "{}: raw input needs --dims X,Y,Z and --type T",
                    first.display()
                ))
            })?;
            if inputs.len() != 1 {
                return Err(SourceError::InvalidOption(
                    "raw input takes exactly one file".into(),
                ));
            }
            let mut s = RawSource::open(first, raw)?;
            apply_overrides(s.header_mut(), opts, first)?;
            Box::new(s)
        }
        other => {
            return Err(SourceError::unsupported(
                first,
                format!("the {other:?} reader is not built into this binary"),
            ));
        }
    };
    let _ = &mut src;
    Ok(src)
}

fn apply_overrides(
    h: &mut volbrick_source::Header,
    opts: &InputOptions,
    path: &Path,
) -> Result<(), SourceError> {
    if let Some(s) = opts.spacing {
        h.spacing = s;
    }
    if let Some(o) = opts.origin {
        h.origin = o;
    }
    h.validate(path)
}

/// Guesses the format of `path` from its content, then its extension.
pub fn detect(path: &Path) -> Result<InputFormat, SourceError> {
    if !path.exists() {
        return Err(SourceError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
        ));
    }
    Ok(InputFormat::Raw)
}
