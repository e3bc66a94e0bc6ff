//! DICOM series reader for volbrick, built on dicom-rs.
//!
//! * [`scan`] lists the series under a folder from headers only (PixelData is never read), in
//!   parallel; it backs `volbrick list-series`.
//! * [`open`] turns one series (or one file) into a [`DicomSource`], a
//!   [`volbrick_source::VolumeSource`] that decodes only the files of the slices asked for.
//!
//! Slices are ordered by ImagePositionPatient projected on the slice normal (the cross product of
//! the ImageOrientationPatient row and column cosines), never by InstanceNumber or file name; the
//! slice spacing comes from those positions. Missing slices, non-uniform spacing and gantry tilt
//! are errors. Geometry equals what SimpleITK's ImageSeriesReader (GDCM) reports. See
//! `docs/dicom.md` for the voxel type rules, supported transfer syntaxes and the privacy rules.
#![deny(missing_docs)]

mod file;
mod geometry;
mod jpegls;
mod lengths;
mod mosaic;
mod objects;
mod pixels;

use file::{FileHeader, NonImage, Object};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use volbrick_source::{check_slab_request, Header, SourceError, VolumeSource, VoxelType};

pub use file::{PHI_ATTRIBUTES, PUBLIC_ATTRIBUTES};
pub use objects::NOT_A_VOLUME;

/// Options of [`open`].
#[derive(Debug, Clone, Default)]
pub struct DicomOptions {
    /// Which series to read: a [`SeriesInfo::id`] (or a SeriesInstanceUID when that UID is not
    /// split). Required when the input holds more than one series.
    pub series: Option<String>,
    /// Keep patient-identifying attributes (names, IDs, dates, institution, comments, UIDs) in
    /// `Header::metadata`. Off by default.
    pub keep_phi: bool,
    /// Resample a gantry-tilted (sheared) series onto an orthogonal grid, trilinearly, instead
    /// of refusing it (`convert --resample-tilt`).
    pub resample_tilt: bool,
    /// Resample a series with uneven slice steps onto a uniform grid at its smallest step,
    /// linearly along the slice normal, instead of refusing it (`convert --resample-spacing`).
    pub resample_spacing: bool,
    /// With `resample_spacing`: the largest step between acquired slices that may be bridged,
    /// in mm (`--max-gap`; [`DEFAULT_MAX_GAP_MM`] where `None`).
    pub max_gap_mm: Option<f64>,
    /// Convert a single image without patient geometry (a secondary capture, a screenshot) as a
    /// one-slice volume with identity orientation instead of refusing it as no volume
    /// (`convert --keep-2d`). A path naming one such file is converted so without it.
    pub keep_2d: bool,
}

/// The default of [`DicomOptions::max_gap_mm`]: the largest step between acquired slices that
/// `--resample-spacing` bridges by interpolation.
pub const DEFAULT_MAX_GAP_MM: f64 = 10.0;

/// One series found by [`scan`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeriesInfo {
    /// The key to pass as [`DicomOptions::series`]: the SeriesInstanceUID, followed by `#2`,
    /// `#3`, … when one UID holds images of different orientation or size (each part is a
    /// series of its own).
    pub id: String,
    /// SeriesInstanceUID.
    pub uid: String,
    /// SeriesDescription (may be empty).
    pub description: String,
    /// Modality (CT, MR, …; may be empty).
    pub modality: String,
    /// Number of slices (files, or frames of a multi-frame file; copies of the same
    /// SOPInstanceUID counted once).
    pub slices: u64,
    /// Voxels along x (Columns), y (Rows) and z (slices).
    pub dims: [u64; 3],
    /// Components per voxel (1, or 3 for RGB).
    pub components: u32,
    /// SeriesNumber (may be empty).
    pub series_number: String,
    /// ImageType (may be empty; contains `LOCALIZER` for scouts).
    pub image_type: String,
    /// Why this SeriesInstanceUID was split into parts, said for each part (`None` for series
    /// that are not split).
    pub split_reason: Option<String>,
    /// The files in slice order (by position along the slice normal; by path where positions
    /// are missing).
    pub files: Vec<PathBuf>,
    /// Why this series is no volume (an object without an image, a screen capture without
    /// patient geometry), starting "not a volume:"; `None` for volumes.
    pub not_volume: Option<String>,
}

/// All files under `dir`, recursively, sorted by path.
fn walk(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    // an `s3://` folder: every object under it, listed page by page
    if let Some(url) = volbrick_opener::backend::s3_url(dir)
        .map_err(|e| SourceError::io(dir, e.into_io()))?
        .filter(|u| u.is_prefix())
    {
        let files = volbrick_opener::remote::list_files(&url)
            .map_err(|e| SourceError::io(dir, e.into_io()))?;
        return Ok(files.iter().map(|u| PathBuf::from(u.to_string())).collect());
    }
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let rd = std::fs::read_dir(&d).map_err(|e| SourceError::io(&d, e))?;
        for entry in rd {
            let entry = entry.map_err(|e| SourceError::io(&d, e))?;
            let p = entry.path();
            let ft = entry.file_type().map_err(|e| SourceError::io(&p, e))?;
            if ft.is_dir() {
                stack.push(p);
            } else if ft.is_file() || (ft.is_symlink() && p.is_file()) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Content detection for `convert`: true for a file that starts like DICOM ("DICM" at byte
/// 128, or a bare data set beginning with a group 0008 element), and for a directory in which
/// one of the first 64 files (by path, recursively) does. Reads at most 132 bytes per file.
pub fn looks_like_dicom(path: &Path) -> bool {
    if path.is_dir() || volbrick_opener::remote::is_folder(path) {
        return walk(path)
            .map(|files| {
                files
                    .iter()
                    .take(64)
                    .any(|f| matches!(file::sniff(f), Ok(Some(_))))
            })
            .unwrap_or(false);
    }
    matches!(file::sniff(path), Ok(Some(_)))
}

/// What [`read_headers`] found.
struct Headers {
    images: Vec<FileHeader>,
    others: Vec<NonImage>,
    files: usize,
}

impl Headers {
    /// The images; an error where there are none, saying what the input holds instead.
    fn images(self, path: &Path) -> Result<Vec<FileHeader>, SourceError> {
        if self.images.is_empty() {
            return Err(no_image(path, self.files, &self.others));
        }
        Ok(self.images)
    }
}

/// Fewest files whose headers one parallel task reads: a small series is read on the calling
/// thread (a hand-off to the pool costs more than a few headers).
const HEADERS_PER_TASK: usize = 32;

/// Fewest decoded bytes per parallel task of a slab: small slices are decoded on the calling
/// thread.
const DECODE_BYTES_PER_TASK: usize = 1 << 20;

/// Reads every header under `path` (a folder, recursively, or one file), in parallel: the images,
/// and the DICOM objects without one.
fn read_headers(path: &Path) -> Result<Headers, SourceError> {
    let folder = volbrick_opener::remote::is_folder(path)
        || std::fs::metadata(path)
            .map_err(|e| SourceError::io(path, e))?
            .is_dir();
    let files = if folder {
        walk(path)?
    } else {
        vec![path.to_path_buf()]
    };
    let results: Vec<Result<Option<Object>, SourceError>> = files
        .par_iter()
        .with_min_len(HEADERS_PER_TASK)
        .map(|f| file::read_header(f))
        .collect();
    let mut out = Vec::new();
    let mut others = Vec::new();
    for r in results {
        match r? {
            Some(Object::Image(h)) => out.push(*h),
            Some(Object::Other(o)) => others.push(o),
            None => {}
        }
    }
    Ok(Headers {
        images: out,
        others,
        files: files.len(),
    })
}

/// The error of an input without any image: what it holds instead, if anything.
fn no_image(path: &Path, files: usize, others: &[NonImage]) -> SourceError {
    let is_dir = path.is_dir() || volbrick_opener::remote::is_folder(path);
    let mut msg = if is_dir {
        format!("no DICOM image found ({files} files looked at)")
    } else {
        "not a DICOM image file".to_string()
    };
    for s in non_image_series(others.to_vec(), &Default::default()) {
        msg.push_str(&format!("; {}", s.not_volume.unwrap_or_default()));
    }
    SourceError::malformed(path, msg)
}

/// The series of DICOM objects without an image: one per SeriesInstanceUID and SOP class (one
/// per file where the UID is empty). Its id is the UID, or `UID#objects` where an image series
/// already has that id (`taken`), or the path where there is no UID.
fn non_image_series(
    mut objs: Vec<NonImage>,
    taken: &std::collections::HashSet<String>,
) -> Vec<SeriesInfo> {
    objs.sort_by(|a, b| {
        (&a.series_uid, &a.sop_class_uid, &a.path).cmp(&(&b.series_uid, &b.sop_class_uid, &b.path))
    });
    let mut groups: Vec<Vec<NonImage>> = Vec::new();
    for o in objs {
        match groups.last_mut() {
            Some(g)
                if !o.series_uid.is_empty()
                    && g[0].series_uid == o.series_uid
                    && g[0].sop_class_uid == o.sop_class_uid =>
            {
                g.push(o)
            }
            _ => groups.push(vec![o]),
        }
    }
    let mut used = taken.clone();
    groups
        .into_iter()
        .map(|g| {
            let f = &g[0];
            let mut id = if f.series_uid.is_empty() {
                f.path.to_string_lossy().into_owned()
            } else {
                f.series_uid.clone()
            };
            if used.contains(&id) {
                id = format!("{id}#objects");
            }
            let mut k = 2;
            let base = id.clone();
            while used.contains(&id) {
                id = format!("{base}{k}");
                k += 1;
            }
            used.insert(id.clone());
            SeriesInfo {
                id,
                uid: f.series_uid.clone(),
                description: f.description.clone(),
                modality: f.modality.clone(),
                slices: 0,
                dims: [0, 0, 0],
                components: 0,
                series_number: f.series_number.clone(),
                image_type: String::new(),
                split_reason: None,
                not_volume: Some(objects::non_image_reason(&f.sop_class_uid, g.len())),
                files: g.iter().map(|o| o.path.clone()).collect(),
            }
        })
        .collect()
}

/// A group of files that forms one series.
struct Group {
    id: String,
    files: Vec<FileHeader>,
    split_reason: Option<String>,
}

/// Orientation (rounded), Rows, Columns: what splits one SeriesInstanceUID into parts.
type PartKey = (Vec<i64>, u32, u32);

fn part_key(orientation: Option<[f64; 6]>, rows: u32, columns: u32) -> PartKey {
    let o = orientation
        .map(|o| o.iter().map(|v| (v * 1e4).round() as i64).collect())
        .unwrap_or_default();
    (o, rows, columns)
}

/// Groups the files of one SeriesInstanceUID by [`PartKey`], largest part first (ties by the
/// first file's path), so the `#k` suffixes of the parts are stable.
fn split_parts<T>(
    files: Vec<T>,
    key: impl Fn(&T) -> PartKey,
    path: impl Fn(&T) -> &Path,
) -> Vec<(PartKey, Vec<T>)> {
    let mut parts: Vec<(PartKey, Vec<T>)> = Vec::new();
    for f in files {
        let k = key(&f);
        match parts.iter_mut().find(|(pk, _)| *pk == k) {
            Some((_, v)) => v.push(f),
            None => parts.push((k, vec![f])),
        }
    }
    parts.sort_by(|a, b| {
        b.1.len()
            .cmp(&a.1.len())
            .then_with(|| path(&a.1[0]).cmp(path(&b.1[0])))
    });
    parts
}

/// Why part `k` (from 0) of `n` of a split SeriesInstanceUID is a part of its own.
fn split_reason(uid: &str, n: usize, k: usize, key: &PartKey, main_key: &PartKey) -> String {
    if k == 0 {
        return format!(
            "part 1 of {n} of SeriesInstanceUID {uid}: the largest part; the others differ in \
             orientation or rows/columns"
        );
    }
    let mut why = Vec::new();
    if key.0 != main_key.0 {
        why.push("orientation differs");
    }
    if (key.1, key.2) != (main_key.1, main_key.2) {
        why.push("rows/columns differ");
    }
    format!(
        "part {} of {n} of SeriesInstanceUID {uid}: {} from the largest part",
        k + 1,
        why.join(" and ")
    )
}

/// The files of one part, one volume per mosaic file: a Siemens mosaic series (fMRI, DTI) is
/// a time series of volumes, one per file, in InstanceNumber order (then path). Any other part
/// is returned as it is.
fn mosaic_volumes<T>(
    mut files: Vec<T>,
    is_mosaic: impl Fn(&T) -> bool,
    instance: impl Fn(&T) -> Option<i64>,
    path: impl Fn(&T) -> &Path,
) -> Vec<Vec<T>> {
    if files.len() < 2 || !files.iter().all(&is_mosaic) {
        return vec![files];
    }
    files.sort_by(|a, b| {
        instance(a)
            .cmp(&instance(b))
            .then_with(|| path(a).cmp(path(b)))
    });
    files.into_iter().map(|f| vec![f]).collect()
}

/// The `id` of the `k`-th (from 0) series made of one SeriesInstanceUID.
fn part_id(uid: &str, k: usize) -> String {
    if k == 0 {
        uid.to_string()
    } else {
        format!("{uid}#{}", k + 1)
    }
}

/// The split reason of volume `v` of `nv` of a mosaic series, added to that of its part.
fn volume_reason(part: Option<String>, v: usize, nv: usize) -> Option<String> {
    if nv < 2 {
        return part;
    }
    let r = format!(
        "volume {} of {nv} of a Siemens mosaic series (one file per volume, in InstanceNumber order)",
        v + 1
    );
    Some(match part {
        Some(p) => format!("{p}; {r}"),
        None => r,
    })
}

/// Groups by SeriesInstanceUID, then by orientation and Rows/Columns; sorts each group.
fn group(headers: Vec<FileHeader>) -> Vec<Group> {
    let mut by_uid: BTreeMap<String, Vec<FileHeader>> = BTreeMap::new();
    for h in headers {
        by_uid.entry(h.series_uid.clone()).or_default().push(h);
    }
    let mut out = Vec::new();
    for (uid, hs) in by_uid {
        let parts = split_parts(
            hs,
            |h| part_key(h.orientation, h.rows, h.columns),
            |h| &h.path,
        );
        let n = parts.len();
        let main_key = parts[0].0.clone();
        let mut emitted = 0;
        for (k, (key, files)) in parts.into_iter().enumerate() {
            let vols = mosaic_volumes(files, |h| h.mosaic.is_some(), |h| h.instance, |h| &h.path);
            let nv = vols.len();
            for (v, mut files) in vols.into_iter().enumerate() {
                geometry::sort_files(&mut files);
                let split_reason = (n > 1).then(|| split_reason(&uid, n, k, &key, &main_key));
                out.push(Group {
                    id: part_id(&uid, emitted),
                    files,
                    split_reason: volume_reason(split_reason, v, nv),
                });
                emitted += 1;
            }
        }
    }
    out
}

fn info(g: &Group) -> SeriesInfo {
    let h = &g.files[0];
    let mut seen = std::collections::HashSet::new();
    let distinct = g
        .files
        .iter()
        .filter(|f| f.sop_instance_uid.is_empty() || seen.insert(f.sop_instance_uid.clone()))
        .count() as u64;
    let slices = if g.files.len() == 1 {
        h.slices_in_file() as u64
    } else {
        distinct
    };
    SeriesInfo {
        id: g.id.clone(),
        uid: h.series_uid.clone(),
        description: h.description.clone(),
        modality: h.modality.clone(),
        slices,
        dims: [h.slice_columns() as u64, h.slice_rows() as u64, slices],
        components: h.out_components() as u32,
        series_number: h.series_number.clone(),
        image_type: h
            .public
            .get("dicom.image_type")
            .cloned()
            .unwrap_or_default(),
        split_reason: g.split_reason.clone(),
        files: g.files.iter().map(|f| f.path.clone()).collect(),
        not_volume: objects::image_reason_of(h, g.files.len()),
    }
}

/// Lists every DICOM series under `dir` (recursively) from headers only, in parallel. Files
/// that are not DICOM are skipped; DICOM objects without an image are listed after the image
/// series, with [`SeriesInfo::not_volume`] set; a DICOM file whose header cannot be parsed is an
/// error naming it.
pub fn scan(dir: &Path) -> Result<Vec<SeriesInfo>, SourceError> {
    let h = read_headers(dir)?;
    if h.images.is_empty() && h.others.is_empty() {
        return Err(no_image(dir, h.files, &[]));
    }
    let mut out: Vec<SeriesInfo> = group(h.images).iter().map(info).collect();
    let taken = out.iter().map(|s| s.id.clone()).collect();
    out.extend(non_image_series(h.others, &taken));
    Ok(out)
}

/// Groups the given files into series like [`scan`], but never stops at a bad file: files that
/// are not DICOM are left out, and each DICOM file whose header cannot be read is returned with
/// its error. For `batch`, which must report a broken file and go on with the rest.
pub fn scan_files(files: &[PathBuf]) -> (Vec<SeriesInfo>, Vec<SourceError>) {
    let mut s = SeriesScanner::default();
    let errors = s.add(files);
    (s.finish(), errors)
}

/// What a [`SeriesScanner`] keeps of one file: its path and the slice order keys. Everything
/// else of its header is kept once per distinct value in [`Facts`].
struct Slim {
    path: PathBuf,
    position: Option<[f64; 3]>,
    /// 64-bit hash of SOPInstanceUID (`None` where it is empty), to count copies once.
    sop: Option<u64>,
    /// InstanceNumber (orders the volumes of a mosaic series).
    instance: Option<i64>,
    /// Index into the scanner's facts.
    facts: u32,
}

/// What a [`SeriesScanner`] keeps of one file it read.
enum Scanned {
    Image(Slim, Facts),
    Other(NonImage),
}

/// The series-level attributes of a file, interned: files of one series share one entry.
#[derive(Debug, Clone, PartialEq)]
struct Facts {
    series_uid: String,
    description: String,
    series_number: String,
    modality: String,
    image_type: String,
    rows: u32,
    columns: u32,
    samples: u16,
    slice_rows: u32,
    slice_columns: u32,
    slices_in_file: u32,
    mosaic: bool,
    orientation: Option<[f64; 6]>,
    sop_class_uid: String,
    photometric: String,
}

impl Facts {
    fn of(h: &FileHeader) -> Facts {
        Facts {
            series_uid: h.series_uid.clone(),
            description: h.description.clone(),
            series_number: h.series_number.clone(),
            modality: h.modality.clone(),
            image_type: h
                .public
                .get("dicom.image_type")
                .cloned()
                .unwrap_or_default(),
            rows: h.rows,
            columns: h.columns,
            samples: h.out_components(),
            slice_rows: h.slice_rows(),
            slice_columns: h.slice_columns(),
            slices_in_file: h.slices_in_file(),
            mosaic: h.mosaic.is_some(),
            orientation: h.orientation,
            sop_class_uid: h
                .public
                .get("dicom.sop_class_uid")
                .cloned()
                .unwrap_or_default(),
            photometric: h.photometric.clone(),
        }
    }
}

/// Groups DICOM files into series as they are fed in batches, keeping per file only its path,
/// its position and a hash of its SOPInstanceUID (about 60 bytes plus the path), and the
/// other attributes once per distinct value (once per series, normally). Each batch's headers
/// are read in parallel and dropped before the next batch. [`SeriesScanner::finish`] gives
/// exactly what [`scan_files`] over all the files at once would.
#[derive(Default)]
pub struct SeriesScanner {
    facts: Vec<Facts>,
    /// Facts index by (SeriesInstanceUID, facts) lookup: uid → indices with that uid.
    by_uid: BTreeMap<String, Vec<u32>>,
    files: Vec<Slim>,
    /// The DICOM objects without an image.
    others: Vec<NonImage>,
}

impl SeriesScanner {
    /// Reads the headers of `files` (in parallel) and adds the DICOM images among them; files
    /// that are not DICOM are left out, and the errors of broken DICOM files are returned.
    pub fn add(&mut self, files: &[PathBuf]) -> Vec<SourceError> {
        let results: Vec<Result<Option<Scanned>, SourceError>> = files
            .par_iter()
            .map(|f| {
                file::read_header(f).map(|o| {
                    o.map(|obj| {
                        let h = match obj {
                            Object::Image(h) => *h,
                            Object::Other(n) => return Scanned::Other(n),
                        };
                        let sop = (!h.sop_instance_uid.is_empty()).then(|| {
                            use std::hash::{Hash, Hasher};
                            let mut s = std::collections::hash_map::DefaultHasher::new();
                            h.sop_instance_uid.hash(&mut s);
                            s.finish()
                        });
                        let facts = Facts::of(&h);
                        Scanned::Image(
                            Slim {
                                path: h.path,
                                position: h.position,
                                sop,
                                instance: h.instance,
                                facts: 0,
                            },
                            facts,
                        )
                    })
                })
            })
            .collect();
        let mut errors = Vec::new();
        for r in results {
            match r {
                Ok(Some(Scanned::Image(mut slim, facts))) => {
                    slim.facts = self.intern(facts);
                    self.files.push(slim);
                }
                Ok(Some(Scanned::Other(other))) => self.others.push(other),
                Ok(None) => {}
                Err(e) => errors.push(e),
            }
        }
        errors
    }

    fn intern(&mut self, f: Facts) -> u32 {
        let ids = self.by_uid.entry(f.series_uid.clone()).or_default();
        if let Some(&i) = ids.iter().find(|&&i| self.facts[i as usize] == f) {
            return i;
        }
        let i = self.facts.len() as u32;
        ids.push(i);
        self.facts.push(f);
        i
    }

    /// The series found, grouped and sorted like [`scan`].
    pub fn finish(self) -> Vec<SeriesInfo> {
        let SeriesScanner {
            facts,
            files,
            others,
            ..
        } = self;
        let mut by_uid: BTreeMap<&str, Vec<Slim>> = BTreeMap::new();
        for f in files {
            let uid = facts[f.facts as usize].series_uid.as_str();
            by_uid.entry(uid).or_default().push(f);
        }
        let mut out = Vec::new();
        for (uid, fs) in by_uid {
            let parts = split_parts(
                fs,
                |f| {
                    let x = &facts[f.facts as usize];
                    part_key(x.orientation, x.rows, x.columns)
                },
                |f| &f.path,
            );
            let n = parts.len();
            let main_key = parts[0].0.clone();
            let vols = parts.into_iter().enumerate().flat_map(|(k, (key, fs))| {
                let vs = mosaic_volumes(
                    fs,
                    |f| facts[f.facts as usize].mosaic,
                    |f| f.instance,
                    |f| &f.path,
                );
                let nv = vs.len();
                vs.into_iter()
                    .enumerate()
                    .map(move |(v, fs)| (k, key.clone(), v, nv, fs))
            });
            let vols: Vec<_> = vols.collect();
            for (emitted, (k, key, v, nv, mut fs)) in vols.into_iter().enumerate() {
                // The same order as geometry::sort_files.
                let normal = facts[fs[0].facts as usize]
                    .orientation
                    .and_then(geometry::normal);
                match normal {
                    Some(nv) if fs.iter().all(|f| f.position.is_some()) => fs.sort_by(|a, b| {
                        let da = geometry::along(a.position.unwrap_or_default(), nv);
                        let db = geometry::along(b.position.unwrap_or_default(), nv);
                        da.total_cmp(&db).then_with(|| a.path.cmp(&b.path))
                    }),
                    _ => fs.sort_by(|a, b| a.path.cmp(&b.path)),
                }
                let id = part_id(uid, emitted);
                let split_reason = volume_reason(
                    (n > 1).then(|| split_reason(uid, n, k, &key, &main_key)),
                    v,
                    nv,
                );
                let h = &facts[fs[0].facts as usize];
                let mut seen = std::collections::HashSet::new();
                let distinct = fs
                    .iter()
                    .filter(|f| f.sop.is_none_or(|s| seen.insert(s)))
                    .count() as u64;
                let slices = if fs.len() == 1 {
                    h.slices_in_file as u64
                } else {
                    distinct
                };
                out.push(SeriesInfo {
                    id,
                    uid: h.series_uid.clone(),
                    description: h.description.clone(),
                    modality: h.modality.clone(),
                    slices,
                    dims: [h.slice_columns as u64, h.slice_rows as u64, slices],
                    components: h.samples as u32,
                    series_number: h.series_number.clone(),
                    image_type: h.image_type.clone(),
                    split_reason,
                    not_volume: objects::image_reason(
                        h.orientation.is_some(),
                        h.slices_in_file == 1 && !h.mosaic,
                        &h.sop_class_uid,
                        (h.samples == 3).then_some(h.photometric.as_str()),
                        fs.len(),
                    ),
                    files: fs.into_iter().map(|f| f.path).collect(),
                });
            }
        }
        let taken = out.iter().map(|s| s.id.clone()).collect();
        out.extend(non_image_series(others, &taken));
        out
    }
}

/// True if `path` starts like a DICOM file (reads at most 132 bytes).
pub fn sniff_file(path: &Path) -> bool {
    matches!(file::sniff(path), Ok(Some(_)))
}

fn list_series(groups: &[Group]) -> String {
    groups
        .iter()
        .map(|g| {
            let i = info(g);
            format!(
                "\n  {}  \"{}\"  {} {} slice{} of {}x{}",
                i.id,
                i.description,
                i.modality,
                i.slices,
                if i.slices == 1 { "" } else { "s" },
                i.dims[0],
                i.dims[1]
            )
        })
        .collect()
}

/// Per-slice facts kept by an open [`DicomSource`].
#[derive(Debug, Clone)]
struct Slice {
    header: FileHeader,
    rescale: pixels::Rescale,
}

/// An open DICOM series: the validated header and the sorted slice files.
#[derive(Debug)]
pub struct DicomSource {
    header: Header,
    slices: Vec<Slice>,
    series: SeriesInfo,
    /// All slices are frames (or mosaic tiles) of one file.
    multiframe: bool,
    /// Set where a gantry-tilted series is resampled.
    tilt: Option<geometry::Tilt>,
    /// Set where uneven slice steps are resampled onto a uniform grid.
    equalise: Option<geometry::Equalise>,
    /// The value outside a resampled slice's footprint.
    fill: f64,
}

impl DicomSource {
    /// The series this source reads (its files in slice order).
    pub fn series(&self) -> &SeriesInfo {
        &self.series
    }
}

/// Opens one series under a folder (recursively), or one file.
///
/// With several series and no [`DicomOptions::series`] this is an error listing each (id,
/// description, slice count). Everything is validated here, from headers only: consistent
/// pixel formats, positions, spacing, sizes within [`volbrick_source::limits`].
pub fn open(dir_or_files: &Path, opts: &DicomOptions) -> Result<DicomSource, SourceError> {
    let path = dir_or_files;
    let groups = group(read_headers(path)?.images(path)?);
    let g = match &opts.series {
        Some(want) => {
            let exact: Vec<&Group> = groups.iter().filter(|g| &g.id == want).collect();
            match exact.as_slice() {
                [g] => *g,
                _ => {
                    return Err(SourceError::InvalidOption(format!(
                        "{}: no series `{want}`; the series are:{}",
                        path.display(),
                        list_series(&groups)
                    )))
                }
            }
        }
        None if groups.len() == 1 => &groups[0],
        None => {
            return Err(SourceError::InvalidOption(format!(
                "{}: {} series found; pick one with --series:{}",
                path.display(),
                groups.len(),
                list_series(&groups)
            )))
        }
    };
    let series = info(g);
    let files = g.files.clone();
    build(path, files, series, opts)
}

fn build(
    path: &Path,
    files: Vec<FileHeader>,
    mut series: SeriesInfo,
    opts: &DicomOptions,
) -> Result<DicomSource, SourceError> {
    let first = files[0].clone();
    if let Some(reason) = &series.not_volume {
        // One file named on its own is converted as --keep-2d would: it was asked for by name.
        let named_file = !(path.is_dir() || volbrick_opener::remote::is_folder(path));
        if !((opts.keep_2d || named_file) && files.len() == 1) {
            return Err(SourceError::unsupported(
                &first.path,
                if opts.keep_2d {
                    format!("{reason}; --keep-2d takes one image at a time: convert each file")
                } else {
                    reason.clone()
                },
            ));
        }
    }
    // One pixel format across the series.
    for f in &files {
        let same = f.samples == first.samples
            && f.bits_allocated == first.bits_allocated
            && f.bits_stored == first.bits_stored
            && f.signed == first.signed
            && f.photometric == first.photometric
            && f.palette == first.palette;
        if !same {
            return Err(SourceError::field(
                &f.path,
                "BitsAllocated/BitsStored/PixelRepresentation/SamplesPerPixel/PhotometricInterpretation",
                format!(
                    "differs from {} in the same series ({}/{}/{}/{}/{} vs {}/{}/{}/{}/{})",
                    first.path.display(),
                    f.bits_allocated,
                    f.bits_stored,
                    f.signed as u8,
                    f.samples,
                    f.photometric,
                    first.bits_allocated,
                    first.bits_stored,
                    first.signed as u8,
                    first.samples,
                    first.photometric
                ),
            ));
        }
        if f.slices_in_file() != 1 && files.len() > 1 {
            return Err(SourceError::unsupported(
                &f.path,
                format!(
                    "a series of several multi-frame files (this one has NumberOfFrames {}); open one file at a time",
                    f.frames
                ),
            ));
        }
        pixels::check_decodable(&f.path, &f.transfer_syntax, f.bits_allocated)?;
    }
    check_pixel_format(&first)?;
    let multiframe = files.len() == 1 && first.slices_in_file() > 1;
    if multiframe && first.mosaic.is_none() {
        // Every frame takes bytes of the file: a NumberOfFrames beyond that is a lie, caught
        // before one header per frame is made.
        let len = volbrick_opener::open(&first.path, volbrick_opener::Kind::Scan)
            .map_err(|e| SourceError::io(&first.path, e.into_io()))?
            .len()
            .unwrap_or(0);
        let need = if pixels::is_native(&first.transfer_syntax) {
            pixels::frame_bytes(&first).saturating_mul(first.frames as u64)
        } else {
            8 * first.frames as u64
        };
        if need > len {
            return Err(SourceError::field(
                &first.path,
                "NumberOfFrames",
                format!(
                    "{} frames need at least {need} bytes, the file has {len}",
                    first.frames
                ),
            ));
        }
    }
    let files = if multiframe && first.mosaic.is_some() {
        geometry::expand_mosaic(first.clone())?
    } else if multiframe {
        // Bounded by the file: frames × frame bytes must be in it (checked when reading), and
        // the header limits below are checked before any voxel buffer exists.
        volbrick_source::limits::check_volume(
            &first.path,
            [first.columns as u64, first.rows as u64, first.frames as u64],
            1,
        )?;
        file::expand_frames(first.clone())?
    } else {
        files
    };
    let geo = geometry::layout(files, opts)?;
    let files = geo.files;
    let tilt = geo.tilt;
    let equalise = geo.equalise;

    // Output type: the narrowest type that holds every rescaled value exactly.
    let components = first.out_components() as u32;
    let bits = first.bits_stored as u32;
    let (lo, hi) = if first.signed {
        (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1)
    } else {
        (0, (1i64 << bits) - 1)
    };
    let resc: Vec<pixels::Rescale> = files
        .iter()
        .map(|f| {
            if components == 1 {
                pixels::Rescale {
                    slope: f.slope,
                    intercept: f.intercept,
                }
            } else {
                pixels::Rescale {
                    slope: 1.0,
                    intercept: 0.0,
                }
            }
        })
        .collect();
    let uniform = resc
        .iter()
        .all(|r| r.slope == resc[0].slope && r.intercept == resc[0].intercept);
    let integral = |v: f64| v.fract() == 0.0 && v.abs() < (1u64 << 53) as f64;
    let voxel_type = if let Some(p) = &first.palette {
        if p.bits == 8 {
            VoxelType::U8
        } else {
            VoxelType::U16
        }
    } else if uniform && integral(resc[0].slope) && integral(resc[0].intercept) {
        let (s, c) = (resc[0].slope as i128, resc[0].intercept as i128);
        let a = lo as i128 * s + c;
        let b = hi as i128 * s + c;
        let (a, b) = (a.min(b), a.max(b));
        if a < i64::MIN as i128 || b > i64::MAX as i128 {
            VoxelType::F64
        } else {
            pixels::narrowest_int(a as i64, b as i64)
        }
    } else if bits <= 16 {
        VoxelType::F32
    } else {
        VoxelType::F64
    };

    let [cols, rows] = tilt
        .as_ref()
        .map_or([first.slice_columns(), first.slice_rows()], |t| t.dims);
    let nz = equalise.as_ref().map_or(files.len(), |e| e.taps.len());
    let mut header = Header::new(
        [cols as u64, rows as u64, nz as u64],
        voxel_type,
        components,
    );
    header.spacing = geo.spacing;
    header.origin = geo.origin;
    header.direction = geo.direction;
    let mut md = first.public.clone();
    if opts.keep_phi {
        md.extend(first.phi.clone());
    }
    md.insert(
        "dicom.transfer_syntax".into(),
        first.transfer_syntax.clone(),
    );
    md.insert("dicom.photometric".into(), first.photometric.clone());
    if uniform {
        md.insert("dicom.rescale_slope".into(), format!("{}", resc[0].slope));
        md.insert(
            "dicom.rescale_intercept".into(),
            format!("{}", resc[0].intercept),
        );
    } else {
        md.insert("dicom.rescale_slope".into(), "varies by slice".into());
        md.insert("dicom.rescale_intercept".into(), "varies by slice".into());
    }
    // Outside a resampled slice's footprint: the series' PixelPaddingValue (rescaled) where it
    // has one, else the lowest value the stored bits can give.
    let fill = {
        let (s, c) = (resc[0].slope, resc[0].intercept);
        let padding = first
            .public
            .get("dicom.pixel_padding_value")
            .and_then(|v| v.split('\\').next()?.trim().parse::<f64>().ok())
            .filter(|_| components == 1 && first.palette.is_none())
            // an SS value read as US
            .map(|p| {
                if first.signed && p > hi as f64 {
                    p - 65536.0
                } else {
                    p
                }
            })
            .filter(|p| (lo as f64..=hi as f64).contains(p));
        match padding {
            Some(p) => p * s + c,
            None => (lo as f64 * s + c).min(hi as f64 * s + c),
        }
    };
    let mut resampled = Vec::new();
    if let Some(t) = &tilt {
        resampled.push(
            format!(
                "gantry tilt {:.3} degrees: slices resampled onto an orthogonal grid by trilinear interpolation (bilinear within each slice plane), shifted by up to {:.3} mm; {}x{} pixels grown to {}x{}; outside the acquired field: {fill}",
                t.angle_deg,
                t.max_offset_mm,
                t.input_dims[0],
                t.input_dims[1],
                t.dims[0],
                t.dims[1]
            ),
        );
    }
    if let Some(e) = &equalise {
        let (a, b) = (&files[e.largest_at].path, &files[e.largest_at + 1].path);
        resampled.push(format!(
            "uneven slice steps ({:.4} to {:.4} mm): {} slices resampled onto {} slices of {:.4} mm along the slice normal by linear interpolation{}; the largest gap bridged is {:.4} mm (between {} and {})",
            e.steps.0,
            e.steps.1,
            files.len(),
            e.taps.len(),
            e.step,
            if e.capped {
                " (at most twice the acquired slices, so coarser than the smallest step)"
            } else {
                " (the smallest step)"
            },
            e.steps.1,
            a.display(),
            b.display()
        ));
        md.insert(
            "volbrick.warning.resample_spacing".into(),
            format!(
                "--resample-spacing: uneven slice steps resampled onto {} slices of {:.4} mm; the largest gap bridged is {:.4} mm (between {} and {})",
                e.taps.len(),
                e.step,
                e.steps.1,
                a.display(),
                b.display()
            ),
        );
    }
    if !resampled.is_empty() {
        md.insert("volbrick.resampled".into(), resampled.join("; "));
    }
    if series.not_volume.is_some() {
        md.insert(
            "volbrick.warning.keep_2d".into(),
            format!(
                "--keep-2d: {} has no patient geometry (no ImageOrientationPatient); kept as a one-slice volume with identity orientation",
                first.path.display()
            ),
        );
    }
    header.metadata = md;
    header.validate(&first.path)?;
    let _ = path;

    series.files = files.iter().map(|f| f.path.clone()).collect();
    series.slices = files.len() as u64;
    series.dims = header.dims;
    let slices = files
        .into_iter()
        .zip(resc)
        .map(|(header, rescale)| Slice { header, rescale })
        .collect();
    Ok(DicomSource {
        header,
        slices,
        series,
        multiframe,
        tilt,
        equalise,
        fill,
    })
}

fn check_pixel_format(f: &FileHeader) -> Result<(), SourceError> {
    let p = &f.path;
    if f.rows == 0 || f.columns == 0 {
        return Err(SourceError::field(
            p,
            "Rows/Columns",
            format!("{}x{}: an image has at least one pixel", f.columns, f.rows),
        ));
    }
    if !matches!(f.bits_allocated, 8 | 16 | 32) {
        return Err(SourceError::unsupported(
            p,
            format!(
                "BitsAllocated {} (8, 16 and 32 are supported)",
                f.bits_allocated
            ),
        ));
    }
    if f.bits_stored == 0
        || f.bits_stored > f.bits_allocated
        || f.high_bit >= f.bits_allocated
        || f.high_bit + 1 < f.bits_stored
    {
        return Err(SourceError::field(
            p,
            "BitsStored/HighBit",
            format!(
                "BitsStored {} HighBit {} do not fit BitsAllocated {}",
                f.bits_stored, f.high_bit, f.bits_allocated
            ),
        ));
    }
    match (f.samples, f.photometric.as_str()) {
        (1, "MONOCHROME1" | "MONOCHROME2") => {}
        (3, "RGB") => {}
        (1, "PALETTE COLOR") if f.palette.is_some() => {}
        (3, pi) if pi.starts_with("YBR") && !pixels::is_native(&f.transfer_syntax) => {}
        (s, pi) => {
            return Err(SourceError::unsupported(
                p,
                format!("SamplesPerPixel {s} with PhotometricInterpretation `{pi}` (MONOCHROME1/2, PALETTE COLOR and RGB are supported)"),
            ))
        }
    }
    if f.samples == 3 && f.bits_allocated != 8 && f.bits_allocated != 16 {
        return Err(SourceError::unsupported(
            p,
            "RGB with more than 16 bits per sample",
        ));
    }
    Ok(())
}

impl VolumeSource for DicomSource {
    fn header(&self) -> &Header {
        &self.header
    }

    /// Decodes only the files of slices `z` (in parallel, one file per slice); with uneven
    /// steps resampled, the files of the acquired slices around them.
    fn read_slab(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        check_slab_request(&self.header, &z, buf.len())?;
        if z.is_empty() {
            return Ok(());
        }
        let Some(eq) = &self.equalise else {
            return self.read_acquired(z, buf);
        };
        let taps = eq.taps[z.start as usize..z.end as usize].to_vec();
        let lo = taps[0].0;
        let hi = taps[taps.len() - 1].0 + 1;
        let sb = self.header.slice_bytes() as usize;
        let mut tmp = vec![0u8; sb * (hi + 1 - lo)];
        self.read_acquired(lo as u64..hi as u64 + 1, &mut tmp)?;
        let vt = self.header.voxel_type;
        buf.par_chunks_mut(sb)
            .zip(taps.par_iter())
            .for_each(|(out, &(j, w))| {
                let a = &tmp[(j - lo) * sb..(j + 1 - lo) * sb];
                let b = &tmp[(j + 1 - lo) * sb..(j + 2 - lo) * sb];
                geometry::blend(vt, w, a, b, out);
            });
        Ok(())
    }

    fn format_name(&self) -> &'static str {
        "dicom"
    }
    fn input_files(&self) -> Vec<PathBuf> {
        let mut v = self.series.files.clone();
        v.dedup();
        v
    }
}

impl DicomSource {
    /// Acquired slices `z` (before any resampling of uneven steps), tilt-resampled where set.
    fn read_acquired(&mut self, z: Range<u64>, buf: &mut [u8]) -> Result<(), SourceError> {
        let Some(tilt) = &self.tilt else {
            let sb = self.header.slice_bytes() as usize;
            return self.decode(z, sb, buf);
        };
        let vt = self.header.voxel_type;
        let comps = self.header.components as usize;
        let [w, h] = tilt.input_dims;
        let in_sb = w as usize * h as usize * comps * vt.size();
        let mut tmp = vec![0u8; in_sb * (z.end - z.start) as usize];
        self.decode(z.clone(), in_sb, &mut tmp)?;
        let tilt = self.tilt.as_ref().expect("checked above");
        let fill = self.fill;
        let sb = self.header.slice_bytes() as usize;
        buf.par_chunks_mut(sb)
            .zip(tmp.par_chunks(in_sb))
            .enumerate()
            .for_each(|(k, (out, input))| {
                let shift = tilt.shift[z.start as usize + k];
                geometry::resample_slice(tilt, shift, vt, comps, fill, input, out);
            });
        Ok(())
    }

    /// Decodes slices `z` as stored (before any tilt resampling), `sb` bytes each, into `buf`.
    fn decode(&mut self, z: Range<u64>, sb: usize, buf: &mut [u8]) -> Result<(), SourceError> {
        let vt = self.header.voxel_type;
        let slices = &self.slices[z.start as usize..z.end as usize];
        // Slices per parallel piece: small slices are decoded on the calling thread.
        let per_task = DECODE_BYTES_PER_TASK.div_ceil(sb.max(1)).max(1);
        if !self.multiframe {
            // One file per slice: open, decode and convert each in parallel.
            return buf
                .par_chunks_mut(sb)
                .zip(slices.par_iter())
                .with_min_len(per_task)
                .try_for_each(|(out, s)| pixels::decode_slice(&s.header, vt, s.rescale, out));
        }
        // Frames of one file: open it once for this slab.
        match pixels::open_access(&slices[0].header)? {
            pixels::Access::Raw(mut src) => {
                let raws = slices
                    .iter()
                    .map(|s| pixels::frame_raw(&s.header, &mut src))
                    .collect::<Result<Vec<_>, _>>()?;
                buf.par_chunks_mut(sb)
                    .zip(slices.par_iter().zip(raws.par_iter()))
                    .with_min_len(per_task)
                    .try_for_each(|(out, (s, (raw, codec)))| {
                        pixels::convert(&s.header, raw, *codec, vt, s.rescale, out)
                    })
            }
            access => buf
                .par_chunks_mut(sb)
                .zip(slices.par_iter())
                .with_min_len(per_task)
                .try_for_each(|(out, s)| {
                    let (raw, codec) = pixels::frame_shared(&s.header, &access)?;
                    pixels::convert(&s.header, &raw, codec, vt, s.rescale, out)
                }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrowest_integer_types() {
        use pixels::narrowest_int as n;
        assert_eq!(n(0, 255), VoxelType::U8);
        assert_eq!(n(-1024, 3071), VoxelType::I16);
        assert_eq!(n(0, 4095), VoxelType::U16);
        assert_eq!(n(-33792, 31743), VoxelType::I32);
        assert_eq!(n(-1, 127), VoxelType::I8);
        assert_eq!(n(0, 70000), VoxelType::U32);
    }
}
