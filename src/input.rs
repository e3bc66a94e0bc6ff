//! Opening user inputs: format detection (content first, extension second) and dispatch to the
//! reader crates under `formats/`.
use std::io::Read;
use std::path::{Path, PathBuf};
use volbrick_raw::{RawOptions, RawSource};
use volbrick_source::{Header, SourceError, VolumeSource};

/// Input formats `convert` understands (`--format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFormat {
    /// Headerless raw voxels described by flags.
    Raw,
    /// NRRD (`.nrrd`, `.nhdr`).
    Nrrd,
    /// MetaImage (`.mha`, `.mhd`).
    MetaImage,
    /// A DICOM series (a directory) or one DICOM file.
    Dicom,
    /// NIfTI-1 (`.nii`, `.nii.gz`, `.hdr`/`.img`).
    Nifti,
    /// Multi-page TIFF or a folder of TIFF slices.
    Tiff,
    /// OME-Zarr (NGFF 0.4/0.5, level 0) or a plain 3D Zarr array (a directory).
    Zarr,
}

impl InputFormat {
    /// The `--format` spelling.
    pub fn name(self) -> &'static str {
        match self {
            InputFormat::Raw => "raw",
            InputFormat::Nrrd => "nrrd",
            InputFormat::MetaImage => "metaimage",
            InputFormat::Dicom => "dicom",
            InputFormat::Nifti => "nifti",
            InputFormat::Tiff => "tiff",
            InputFormat::Zarr => "zarr",
        }
    }
}

impl std::str::FromStr for InputFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "raw" => Ok(InputFormat::Raw),
            "nrrd" => Ok(InputFormat::Nrrd),
            "metaimage" | "mha" | "mhd" => Ok(InputFormat::MetaImage),
            "dicom" => Ok(InputFormat::Dicom),
            "nifti" => Ok(InputFormat::Nifti),
            "tiff" => Ok(InputFormat::Tiff),
            "zarr" | "ome-zarr" => Ok(InputFormat::Zarr),
            other => Err(format!(
                "unknown format `{other}` (expected raw, nrrd, metaimage, dicom, nifti, tiff or zarr)"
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

/// A source whose header can be adjusted (geometry overrides) after opening.
struct Overridden {
    inner: Box<dyn VolumeSource>,
    header: Header,
}

impl VolumeSource for Overridden {
    fn header(&self) -> &Header {
        &self.header
    }
    fn read_slab(&mut self, z: std::ops::Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        self.inner.read_slab(z, buf)
    }
    fn format_name(&self) -> &'static str {
        self.inner.format_name()
    }
    fn input_files(&self) -> Vec<PathBuf> {
        self.inner.input_files()
    }
}

/// Opens `inputs` as one volume source, applying geometry overrides.
pub fn open_input(
    inputs: &[PathBuf],
    opts: &InputOptions,
) -> Result<Box<dyn VolumeSource>, SourceError> {
    let first = inputs
        .first()
        .ok_or_else(|| SourceError::InvalidOption("no input given".into()))?;
    for p in inputs {
        if !p.exists() {
            return Err(SourceError::io(
                p,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
    }
    let format = match opts.format {
        Some(f) => f,
        None if opts.raw.is_some() => InputFormat::Raw,
        None => detect(first)?,
    };
    if opts.timestep.is_some() && format != InputFormat::Nrrd {
        return Err(SourceError::Usage(format!(
            "{}: --timestep only applies to 4D NRRD input, not to {} input",
            first.display(),
            format.name()
        )));
    }
    if inputs.len() > 1 && format != InputFormat::Tiff {
        return Err(SourceError::InvalidOption(format!(
            "{} input takes one file or directory; several inputs are only accepted as TIFF slices",
            format.name()
        )));
    }
    let src: Box<dyn VolumeSource> = match format {
        InputFormat::Raw => {
            let raw = opts.raw.as_ref().ok_or_else(|| {
                SourceError::Usage(format!(
                    "{}: raw input needs --dims X,Y,Z and --type T",
                    first.display()
                ))
            })?;
            Box::new(RawSource::open(first, raw)?)
        }
        InputFormat::Nifti => Box::new(volbrick_nifti::open(
            first,
            &volbrick_nifti::NiftiOptions::default(),
        )?),
        InputFormat::Tiff => {
            let o = volbrick_tiff::TiffOptions::default();
            if inputs.len() > 1 {
                Box::new(volbrick_tiff::open_slices(inputs, &o)?)
            } else {
                Box::new(volbrick_tiff::open(first, &o)?)
            }
        }
        InputFormat::Dicom => Box::new(volbrick_dicom::open(
            first,
            &volbrick_dicom::DicomOptions {
                series: opts.series.clone(),
                keep_phi: opts.keep_phi,
            },
        )?),
        InputFormat::Nrrd => Box::new(volbrick_nrrd::open(
            first,
            &volbrick_nrrd::NrrdOptions {
                timestep: opts.timestep,
            },
        )?),
        InputFormat::Zarr => Box::new(volbrick_zarr::open(first)?),
        InputFormat::MetaImage => Box::new(volbrick_metaimage::open(
            first,
            &volbrick_metaimage::MetaImageOptions::default(),
        )?),
    };
    if opts.raw.is_some() && format != InputFormat::Raw {
        return Err(SourceError::Usage(
            "--dims/--type only apply to raw input".into(),
        ));
    }
    let mut header = src.header().clone();
    if let Some(s) = opts.spacing {
        header.spacing = s;
    }
    if let Some(o) = opts.origin {
        header.origin = o;
    }
    header.validate(first)?;
    Ok(Box::new(Overridden { inner: src, header }))
}

fn has_ext(p: &Path, exts: &[&str]) -> bool {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    exts.iter().any(|e| name.ends_with(e))
}

/// Guesses the format of `path`: a directory is a DICOM series or a TIFF stack; a file is
/// recognised by its magic bytes first, then by its extension.
pub fn detect(path: &Path) -> Result<InputFormat, SourceError> {
    if path.is_dir() {
        if volbrick_zarr::looks_like_zarr(path) {
            return Ok(InputFormat::Zarr);
        }
        if volbrick_dicom::looks_like_dicom(path) {
            return Ok(InputFormat::Dicom);
        }
        if volbrick_tiff::list_slices(path).is_ok_and(|v| !v.is_empty()) {
            return Ok(InputFormat::Tiff);
        }
        return Err(SourceError::malformed(
            path,
            "the directory holds neither DICOM files, TIFF slices nor a Zarr store",
        ));
    }
    let mut head = Vec::with_capacity(4096);
    std::fs::File::open(path)
        .and_then(|f| f.take(4096).read_to_end(&mut head))
        .map_err(|e| SourceError::io(path, e))?;
    if head.is_empty() {
        return Err(SourceError::malformed(path, "the file is empty"));
    }
    if volbrick_nrrd::sniff(&head) {
        return Ok(InputFormat::Nrrd);
    }
    if volbrick_tiff::sniff(&head) {
        return Ok(InputFormat::Tiff);
    }
    if volbrick_nifti::sniff(&head) {
        return Ok(InputFormat::Nifti);
    }
    if head.len() >= 132 && &head[128..132] == b"DICM" {
        return Ok(InputFormat::Dicom);
    }
    if volbrick_metaimage::sniff(&head) {
        return Ok(InputFormat::MetaImage);
    }
    if has_ext(path, &[".nrrd", ".nhdr"]) {
        return Ok(InputFormat::Nrrd);
    }
    if has_ext(path, &[".mha", ".mhd"]) {
        return Ok(InputFormat::MetaImage);
    }
    if volbrick_nifti::has_nifti_extension(path) {
        return Ok(InputFormat::Nifti);
    }
    if volbrick_tiff::has_tiff_extension(path) {
        return Ok(InputFormat::Tiff);
    }
    if volbrick_dicom::looks_like_dicom(path) || has_ext(path, &[".dcm"]) {
        return Ok(InputFormat::Dicom);
    }
    if has_ext(path, &[".raw"]) {
        // raw voxels say nothing about themselves: the flags that describe them are missing
        return Err(SourceError::Usage(format!(
            "{}: raw input needs --dims X,Y,Z and --type T",
            path.display()
        )));
    }
    Err(SourceError::malformed(
        path,
        "cannot tell the format from its content or extension; give --format, or --dims and \
         --type for raw data",
    ))
}
