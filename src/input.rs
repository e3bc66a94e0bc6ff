//! Opening user inputs: format detection (content first, extension second) and dispatch to the
//! reader crates under `formats/`.

use std::path::{Path, PathBuf};
use volbrick_raw::{RawOptions, RawSource};
use volbrick_source::{Header, SourceError, VolumeSource};

/// Opens the inputs of one format with the user's options.
pub type OpenFn = fn(&[PathBuf], &InputOptions) -> Result<Box<dyn VolumeSource>, SourceError>;

/// One reader in the format table: its names, how it is recognised and how it is opened. A new
/// reader is one crate plus one entry in the `formats!` list (which also makes its
/// [`InputFormat`]).
pub struct Format {
    /// Which format this entry is.
    pub id: InputFormat,
    /// The `--format` spelling (also the name in messages).
    pub name: &'static str,
    /// Further `--format` spellings.
    pub aliases: &'static [&'static str],
    /// Lower-case file name endings of a file that stands for a whole volume (batch discovery
    /// treats these as inputs of their own).
    pub extensions: &'static [&'static str],
    /// Further endings this reader opens when named directly (e.g. the `.img` of a NIfTI pair).
    pub also_opens: &'static [&'static str],
    /// Recognises a file from its first 4 KiB (and its path, for readers that look further).
    pub sniff: Option<fn(&Path, &[u8]) -> bool>,
    /// Recognises a directory as one input of this format.
    pub sniff_dir: Option<fn(&Path) -> bool>,
    /// Opens the inputs (one path, or several TIFF slices).
    pub open: OpenFn,
}

/// `InputFormat` and [`FORMATS`] from one list of entries `Id { field: value, … }` (the fields
/// of [`Format`] but `id`).
macro_rules! formats {
    ($($(#[$doc:meta])* $id:ident { $($field:ident: $value:expr),* $(,)? })*) => {
        /// Input formats `convert` understands (`--format`): one per entry of [`FORMATS`].
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum InputFormat {
            $($(#[$doc])* $id,)*
        }

        /// Every reader. Detection tries each entry in this order: directories by `sniff_dir`,
        /// files by content (`sniff`) first and by name (`extensions`, `also_opens`) second.
        pub const FORMATS: &[Format] = &[$(Format { id: InputFormat::$id, $($field: $value),* },)*];
    };
}

formats! {
    /// OME-Zarr (NGFF 0.4/0.5, level 0) or a plain 3D Zarr array (a directory).
    Zarr {
        name: "zarr",
        aliases: &["ome-zarr"],
        extensions: &[],
        also_opens: &[],
        sniff: None,
        sniff_dir: Some(volbrick_zarr::looks_like_zarr),
        open: |p, o| {
            let opts = volbrick_zarr::ZarrOptions {
                allow_empty: o.allow_empty,
            };
            Ok(Box::new(volbrick_zarr::open_with(&p[0], &opts)?))
        }
    }
    /// NRRD (`.nrrd`, `.nhdr`).
    Nrrd {
        name: "nrrd",
        aliases: &[],
        extensions: &[".nrrd", ".nhdr"],
        also_opens: &[],
        sniff: Some(|_, head| volbrick_nrrd::sniff(head)),
        sniff_dir: None,
        open: |p, o| {
            let opts = volbrick_nrrd::NrrdOptions {
                timestep: o.timestep,
            };
            Ok(Box::new(volbrick_nrrd::open(&p[0], &opts)?))
        }
    }
    /// A DICOM series (a directory) or one DICOM file.
    Dicom {
        name: "dicom",
        aliases: &[],
        // one file is usually a slice: batch discovery groups DICOM files into series by content
        extensions: &[],
        also_opens: &[".dcm"],
        sniff: Some(|path, head| {
            (head.len() >= 132 && &head[128..132] == b"DICM")
                || volbrick_dicom::looks_like_dicom(path)
        }),
        sniff_dir: Some(volbrick_dicom::looks_like_dicom),
        open: |p, o| {
            let opts = volbrick_dicom::DicomOptions {
                series: o.series.clone(),
                keep_phi: o.keep_phi,
                resample_tilt: o.resample_tilt,
                resample_spacing: o.resample_spacing,
                max_gap_mm: o.max_gap_mm,
                keep_2d: o.keep_2d,
            };
            Ok(Box::new(volbrick_dicom::open(&p[0], &opts)?))
        }
    }
    /// Multi-page TIFF or a folder of TIFF slices.
    Tiff {
        name: "tiff",
        aliases: &[],
        extensions: &[".tif", ".tiff"],
        also_opens: &[],
        sniff: Some(|_, head| volbrick_tiff::sniff(head)),
        sniff_dir: Some(|dir| volbrick_tiff::list_slices(dir).is_ok_and(|v| !v.is_empty())),
        open: |p, _| {
            let o = volbrick_tiff::TiffOptions::default();
            Ok(if p.len() > 1 {
                Box::new(volbrick_tiff::open_slices(p, &o)?)
            } else {
                Box::new(volbrick_tiff::open(&p[0], &o)?)
            })
        }
    }
    /// NIfTI-1 (`.nii`, `.nii.gz`, `.hdr`/`.img`).
    Nifti {
        name: "nifti",
        aliases: &[],
        extensions: &[".nii", ".nii.gz", ".hdr"],
        also_opens: &[".img", ".img.gz"],
        sniff: Some(|_, head| volbrick_nifti::sniff(head)),
        sniff_dir: None,
        open: |p, _| {
            let o = volbrick_nifti::NiftiOptions::default();
            Ok(Box::new(volbrick_nifti::open(&p[0], &o)?))
        }
    }
    /// MetaImage (`.mha`, `.mhd`).
    MetaImage {
        name: "metaimage",
        aliases: &["mha", "mhd"],
        extensions: &[".mha", ".mhd"],
        also_opens: &[],
        sniff: Some(|_, head| volbrick_metaimage::sniff(head)),
        sniff_dir: None,
        open: |p, _| {
            let o = volbrick_metaimage::MetaImageOptions::default();
            Ok(Box::new(volbrick_metaimage::open(&p[0], &o)?))
        }
    }
    /// Headerless raw voxels described by flags.
    Raw {
        name: "raw",
        aliases: &[],
        extensions: &[],
        also_opens: &[],
        sniff: None,
        sniff_dir: None,
        open: |p, o| {
            let raw = o.raw.as_ref().ok_or_else(|| raw_needs_flags(&p[0]))?;
            Ok(Box::new(RawSource::open(&p[0], raw)?))
        }
    }
}

fn raw_needs_flags(path: &Path) -> SourceError {
    SourceError::Usage(format!(
        "{}: raw input needs --dims X,Y,Z and --type T",
        path.display()
    ))
}

impl InputFormat {
    /// This format's entry in [`FORMATS`].
    pub fn entry(self) -> &'static Format {
        FORMATS
            .iter()
            .find(|f| f.id == self)
            .expect("every InputFormat has an entry in FORMATS")
    }

    /// The `--format` spelling.
    pub fn name(self) -> &'static str {
        self.entry().name
    }
}

impl std::str::FromStr for InputFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        FORMATS
            .iter()
            .find(|f| f.name == s || f.aliases.contains(&s))
            .map(|f| f.id)
            .ok_or_else(|| {
                let names: Vec<&str> = FORMATS.iter().map(|f| f.name).collect();
                format!(
                    "unknown format `{s}` (expected one of {})",
                    names.join(", ")
                )
            })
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
    /// DICOM `--resample-tilt`.
    pub resample_tilt: bool,
    /// DICOM `--resample-spacing`.
    pub resample_spacing: bool,
    /// DICOM `--max-gap` (mm).
    pub max_gap_mm: Option<f64>,
    /// DICOM `--keep-2d`.
    pub keep_2d: bool,
    /// 4D inputs: `--timestep`.
    pub timestep: Option<u64>,
    /// Zarr: `--allow-empty` (a store without any chunk reads as all fill values).
    pub allow_empty: bool,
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
        // an `s3://` input is checked when it is opened (a HEAD naming the URL)
        let remote = matches!(crate::opener::backend::s3_url(p), Ok(Some(_)));
        if !remote && !p.exists() {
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
    if opts.allow_empty && format != InputFormat::Zarr {
        return Err(SourceError::Usage(format!(
            "{}: --allow-empty only applies to OME-Zarr input, not to {} input",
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
    let src = (format.entry().open)(inputs, opts)?;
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
    header.validate(first).map_err(|e| match e {
        // name the flag when the value came from it
        SourceError::BadField {
            path,
            field,
            message,
        } if (field == "origin" && opts.origin.is_some())
            || (field == "spacing" && opts.spacing.is_some()) =>
        {
            SourceError::BadField {
                message: format!("set by --{field}: {message}"),
                path,
                field,
            }
        }
        e => e,
    })?;
    Ok(Box::new(Overridden { inner: src, header }))
}

/// True if the lower-cased file name of `p` ends with one of `endings`.
pub fn has_ending(p: &Path, endings: &[&str]) -> bool {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    endings.iter().any(|e| name.ends_with(e))
}

/// Guesses the format of `path` from [`FORMATS`]: a directory by each reader's directory check,
/// a file by its first bytes first and by its name second.
pub fn detect(path: &Path) -> Result<InputFormat, SourceError> {
    if path.is_dir()
        || crate::opener::remote::is_folder(path)
        || volbrick_zarr::is_remote_store(path)
    {
        return FORMATS
            .iter()
            .find(|f| f.sniff_dir.is_some_and(|s| s(path)))
            .map(|f| f.id)
            .ok_or_else(|| {
                SourceError::malformed(
                    path,
                    "the directory holds neither DICOM files, TIFF slices nor a Zarr store",
                )
            });
    }
    let head = crate::opener::open(path, crate::opener::Kind::Scan)
        .and_then(|s| s.read_head(4096))
        .map_err(|e| SourceError::io(path, e.into_io()))?;
    if head.is_empty() {
        return Err(SourceError::malformed(path, "the file is empty"));
    }
    let by_content = FORMATS
        .iter()
        .find(|f| f.sniff.is_some_and(|s| s(path, &head)));
    let by_name = || {
        FORMATS
            .iter()
            .find(|f| has_ending(path, f.extensions) || has_ending(path, f.also_opens))
    };
    if let Some(f) = by_content.or_else(by_name) {
        return Ok(f.id);
    }
    if has_ending(path, &[".raw"]) {
        // raw voxels say nothing about themselves: the flags that describe them are missing
        return Err(raw_needs_flags(path));
    }
    Err(SourceError::malformed(
        path,
        "cannot tell the format from its content or extension; give --format, or --dims and \
         --type for raw data",
    ))
}
