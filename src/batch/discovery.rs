//! Finding every convertible input under a tree, from headers only.
//!
//! The walk streams (walkdir, one directory open at a time, entries sorted by name) and keeps
//! per file only its path and, for DICOM files, the few header fields that group them into
//! series; no voxel data is read. Classification, in order:
//! - `.nrrd`/`.nhdr`, `.mha`/`.mhd`, `.nii`/`.nii.gz`/`.hdr`: one item each, opened with its
//!   reader to learn dims, type and the data files it reads; those data files (`.raw` beside
//!   an `.nhdr`, `.img` beside an `.hdr`) are then not counted again;
//! - `.tif`/`.tiff`: a folder with two or more is one stack (slices in natural name order), a
//!   lone one is a (multi-page) file;
//! - a Zarr store (OME-Zarr or a plain array: a folder `convert` reads as Zarr, by the rule of
//!   [`volbrick_zarr::looks_like_zarr`]) is one item, and nothing inside it is walked; under an
//!   `s3://` ROOT the candidates are the folders of the listing named `….zarr` or holding Zarr
//!   metadata, shallowest first;
//! - anything that starts like DICOM: grouped by SeriesInstanceUID (then orientation and
//!   size) over the whole tree, whatever the folder layout; one item per series part;
//! - everything else is skipped with the reason.
use super::naming::{self, Fields};
use super::{BatchError, Item, Skipped, WorkList};
use crate::convert::flags::ConvertFlags;
use crate::input::{open_input, InputFormat, FORMATS};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// What discovery needs.
#[derive(Debug, Clone)]
pub struct DiscoveryOptions {
    /// The tree.
    pub root: PathBuf,
    /// Output folder (left out of the walk when it lies inside ROOT).
    pub out_dir: PathBuf,
    /// Batch-wide convert options.
    pub flags: ConvertFlags,
    /// `--name`, if given.
    pub template: Option<String>,
    /// `--skip-localizers`.
    pub skip_localizers: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Header(InputFormat),
    Tiff,
    Data,
    Container,
    Other,
}

/// DICOM files whose full headers are held at once (then reduced to path and sort keys).
const DICOM_BATCH: usize = 1024;

fn classify(p: &Path) -> Kind {
    let n = p
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let ends = |e: &[&str]| e.iter().any(|x| n.ends_with(x));
    if let Some(f) = FORMATS
        .iter()
        .find(|f| f.id != InputFormat::Tiff && ends(f.extensions))
    {
        Kind::Header(f.id)
    } else if ends(InputFormat::Tiff.entry().extensions) {
        Kind::Tiff
    } else if ends(&[
        ".raw", ".img", ".zraw", ".raw.gz", ".raw.bz2", ".dat", ".bin",
    ]) {
        Kind::Data
    } else if ends(&[".vbk"]) {
        Kind::Container
    } else {
        Kind::Other
    }
}

fn rel(root: &Path, p: &Path) -> String {
    let r = p.strip_prefix(root).unwrap_or(p);
    let s: Vec<String> = r
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    s.join("/")
}

fn rel_dir(root: &Path, p: &Path) -> String {
    p.parent().map(|d| rel(root, d)).unwrap_or_default()
}

fn common_dir(files: &[PathBuf]) -> PathBuf {
    let mut it = files.iter();
    let Some(first) = it.next() else {
        return PathBuf::new();
    };
    let mut base: PathBuf = first.parent().map(Path::to_path_buf).unwrap_or_default();
    for f in it {
        while !f.starts_with(&base) {
            if !base.pop() {
                return PathBuf::new();
            }
        }
    }
    base
}

/// The bytes of `files` ([`super::fingerprint::stat`]: a file's size, an object's listed size).
fn file_bytes(files: &[PathBuf]) -> u64 {
    files.iter().map(|f| super::fingerprint::stat(f).0).sum()
}

/// The bytes of the files under the folder `dir` (a Zarr store's size).
fn tree_bytes(dir: &Path) -> u64 {
    walkdir::WalkDir::new(dir)
        .follow_links(false)
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_file())
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum()
}

/// Zarr metadata files: a folder holding one may be a store.
const ZARR_META: [&str; 3] = ["zarr.json", ".zattrs", ".zarray"];

/// Splits the listing of an `s3://` ROOT (object URLs) into the Zarr stores under it and the
/// other objects. Candidates are the folders named `….zarr` and those holding Zarr metadata;
/// shallowest first, each that [`volbrick_zarr::looks_like_zarr`] accepts is a store (unless
/// it lies inside one already), and every object inside a store belongs to it.
fn remote_stores(root: &Path, listed: Vec<PathBuf>) -> (Vec<PathBuf>, Vec<PathBuf>) {
    let base = format!("{}/", root.display().to_string().trim_end_matches('/'));
    let rel_of = |p: &PathBuf| -> Option<String> {
        p.to_str()
            .and_then(|s| s.strip_prefix(&base))
            .map(str::to_string)
    };
    // candidate folders relative to ROOT ("" is ROOT itself), shallowest first
    let depth = |s: &str| {
        if s.is_empty() {
            0
        } else {
            s.matches('/').count() + 1
        }
    };
    let mut candidates: std::collections::BTreeSet<(usize, String)> = Default::default();
    for p in &listed {
        let Some(r) = rel_of(p) else { continue };
        let parts: Vec<&str> = r.split('/').collect();
        for i in 0..parts.len().saturating_sub(1) {
            if parts[i].to_ascii_lowercase().ends_with(".zarr") {
                candidates.insert((i + 1, parts[..=i].join("/")));
            }
        }
        if parts.last().is_some_and(|n| ZARR_META.contains(n)) {
            let dir = parts[..parts.len() - 1].join("/");
            candidates.insert((depth(&dir), dir));
        }
    }
    let inside = |r: &str, store: &str| store.is_empty() || r.starts_with(&format!("{store}/"));
    let mut stores: Vec<String> = Vec::new();
    for (_, c) in candidates {
        if stores.iter().any(|s| inside(&c, s)) {
            continue;
        }
        let url = PathBuf::from(format!("{base}{c}/"));
        if volbrick_zarr::looks_like_zarr(&url) {
            stores.push(c);
        }
    }
    let rest = listed
        .into_iter()
        .filter(|p| rel_of(p).is_none_or(|r| !stores.iter().any(|s| inside(&r, s))))
        .collect();
    let stores = stores
        .into_iter()
        .map(|s| PathBuf::from(format!("{base}{s}").trim_end_matches('/').to_string()))
        .collect();
    (stores, rest)
}

/// Opens a file item's input with its reader (headers only) and fills in what it says.
pub(crate) fn probe(item: &mut Item) {
    let content = match item.flags.resolve() {
        Ok(c) => c,
        Err(e) => {
            item.error = Some(e);
            return;
        }
    };
    match open_input(&item.inputs, &content.input) {
        Ok(src) => {
            let h = src.header();
            if content.input.spacing.is_some() || content.input.origin.is_some() {
                let mut plain = content.input.clone();
                plain.spacing = None;
                plain.origin = None;
                if let Ok(orig) = open_input(&item.inputs, &plain) {
                    let o = orig.header();
                    if o.spacing != h.spacing {
                        item.warnings.push(format!(
                            "spacing overridden: the header says {:?}, --spacing gives {:?}",
                            o.spacing, h.spacing
                        ));
                    }
                    if o.origin != h.origin {
                        item.warnings.push(format!(
                            "origin overridden: the header says {:?}, --origin gives {:?}",
                            o.origin, h.origin
                        ));
                    }
                }
            }
            item.format = src.format_name().to_string();
            item.dims = Some(h.dims);
            item.voxel_type = Some(h.voxel_type.to_string());
            item.components = h.components;
            item.est_bytes = h.total_bytes();
            item.files = super::fingerprint::files_of(&*src, &item.inputs);
            item.input_bytes = file_bytes(&item.files);
        }
        Err(volbrick_source::SourceError::Unsupported { feature, .. })
            if feature.starts_with(volbrick_dicom::NOT_A_VOLUME) =>
        {
            item.input_bytes = file_bytes(&item.inputs);
            item.files = item.inputs.clone();
            item.format = "dicom".into();
            item.not_volume = Some(feature);
        }
        Err(e) => {
            item.input_bytes = file_bytes(&item.inputs);
            item.est_bytes = item.input_bytes;
            item.files = item.inputs.clone();
            item.error = Some(e.to_string());
        }
    }
}

/// The voxel type `convert` gives `item`: the one probing found, or else (a DICOM series, which
/// discovery groups without opening) the one its reader's headers give; `None` when the input
/// cannot be opened (its conversion fails anyway).
pub fn voxel_type(item: &Item) -> Option<String> {
    if let Some(t) = &item.voxel_type {
        return Some(t.clone());
    }
    let content = item.flags.resolve().ok()?;
    open_input(&item.inputs, &content.input)
        .ok()
        .map(|src| src.header().voxel_type.to_string())
}

fn name_for(o: &DiscoveryOptions, f: &Fields, dicom: bool) -> PathBuf {
    let t = o.template.as_deref().unwrap_or(if dicom {
        naming::DEFAULT_TEMPLATE
    } else {
        naming::DEFAULT_FILE_TEMPLATE
    });
    naming::expand(t, f)
}

/// Walks `o.root` and builds the work list (every shard's), sorted by key.
pub fn discover(o: &DiscoveryOptions) -> Result<WorkList, BatchError> {
    let root = &o.root;
    // an `s3://` prefix: every object under it, from one listing (page by page)
    let remote = crate::opener::remote::is_folder(root);
    if !remote && !root.is_dir() {
        return Err(BatchError::Usage(format!(
            "{}: not a directory (batch ROOT is a folder to walk; give a single file to \
             `volbrick convert`, or list inputs with --manifest)",
            root.display()
        )));
    }
    let out_canon = std::fs::canonicalize(&o.out_dir).ok();
    let mut headers: Vec<(PathBuf, InputFormat)> = Vec::new();
    let mut tiffs: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    // DICOM headers are read in batches of DICOM_BATCH files and reduced at once to what
    // groups and sorts them (volbrick_dicom::SeriesScanner); broken files become items.
    let mut scanner = volbrick_dicom::SeriesScanner::default();
    let mut dicom: Vec<PathBuf> = Vec::with_capacity(DICOM_BATCH);
    let mut dicom_errors = Vec::new();
    let mut other: Vec<(PathBuf, Kind)> = Vec::new();
    let listed: Vec<PathBuf> = match crate::opener::backend::s3_url(root) {
        Ok(Some(url)) if remote => crate::opener::remote::list_files(&url)
            .map_err(|e| BatchError::io(root, e.into_io()))?
            .iter()
            .map(|u| PathBuf::from(u.to_string()))
            .collect(),
        _ => Vec::new(),
    };
    let mut visit = |p: PathBuf| match classify(&p) {
        Kind::Header(f) => headers.push((p, f)),
        Kind::Tiff => tiffs
            .entry(p.parent().map(Path::to_path_buf).unwrap_or_default())
            .or_default()
            .push(p),
        k => {
            if volbrick_dicom::sniff_file(&p) {
                dicom.push(p);
                if dicom.len() == DICOM_BATCH {
                    dicom_errors.extend(scanner.add(&dicom));
                    dicom.clear();
                }
            } else {
                other.push((p, k));
            }
        }
    };
    // Zarr stores: one item each; the walk does not enter them.
    let mut stores: Vec<PathBuf> = Vec::new();
    let walker = (!remote)
        .then(|| {
            walkdir::WalkDir::new(root)
                .follow_links(false)
                .sort_by_file_name()
                .into_iter()
                .filter_entry(|e| {
                    if !e.file_type().is_dir() {
                        return true;
                    }
                    if out_canon
                        .as_ref()
                        .is_some_and(|oc| std::fs::canonicalize(e.path()).is_ok_and(|c| &c == oc))
                    {
                        return false;
                    }
                    if volbrick_zarr::looks_like_zarr(e.path()) {
                        stores.push(e.path().to_path_buf());
                        return false;
                    }
                    true
                })
        })
        .into_iter()
        .flatten();
    for entry in walker {
        let entry = entry.map_err(|e| {
            let p = e.path().unwrap_or(root).to_path_buf();
            BatchError::io(
                &p,
                e.into_io_error()
                    .unwrap_or_else(|| std::io::Error::other("file system loop")),
            )
        })?;
        if !entry.file_type().is_file() {
            continue;
        }
        visit(entry.into_path());
    }
    let listed = if remote {
        let (found, rest) = remote_stores(root, listed);
        stores.extend(found);
        rest
    } else {
        listed
    };
    for p in listed {
        visit(p);
    }
    let mut items: Vec<Item> = Vec::new();
    let mut skipped: Vec<Skipped> = Vec::new();
    let base = |inputs: Vec<PathBuf>, key: String| Item::new(key, inputs, o.flags.clone());
    // Header formats and TIFF.
    for (p, f) in &headers {
        let mut it = base(vec![p.clone()], rel(root, p));
        probe(&mut it);
        if it.format.is_empty() {
            it.format = f.name().to_string();
        }
        let fields = Fields {
            dir: rel_dir(root, p),
            name: naming::stem(p),
            format: it.format.clone(),
            ..Default::default()
        };
        it.output = name_for(o, &fields, false);
        items.push(it);
    }
    for (dir, files) in &tiffs {
        let mut it = if files.len() >= 2 {
            let input = if remote {
                PathBuf::from(format!("{}/", dir.display()))
            } else {
                dir.clone()
            };
            let mut it = base(vec![input], format!("{}/", rel(root, dir)));
            it.flags.format = Some(InputFormat::Tiff);
            it
        } else {
            base(vec![files[0].clone()], rel(root, &files[0]))
        };
        probe(&mut it);
        it.format = "tiff".into();
        let p = &it.inputs[0];
        let fields = Fields {
            dir: rel_dir(root, p),
            name: naming::stem(p),
            format: "tiff".into(),
            ..Default::default()
        };
        it.output = name_for(o, &fields, false);
        items.push(it);
    }
    for store in &stores {
        // an `s3://` folder is a key prefix ending in `/`
        let input = if remote {
            PathBuf::from(format!("{}/", store.display()))
        } else {
            store.clone()
        };
        // ROOT itself may be the store: its output goes straight into OUT_DIR
        let at_root = rel(root, store).is_empty();
        let key = if at_root {
            naming::stem(store)
        } else {
            rel(root, store)
        };
        let mut it = base(vec![input], key);
        it.flags.format = Some(InputFormat::Zarr);
        probe(&mut it);
        if it.format.is_empty() {
            it.format = "zarr".into();
        }
        if !remote {
            it.input_bytes = tree_bytes(store);
        }
        let fields = Fields {
            dir: if at_root {
                String::new()
            } else {
                rel_dir(root, store)
            },
            name: naming::stem(store),
            format: it.format.clone(),
            ..Default::default()
        };
        it.output = name_for(o, &fields, false);
        items.push(it);
    }
    // DICOM: one grouping over the whole tree.
    dicom_errors.extend(scanner.add(&dicom));
    drop(dicom);
    let series = scanner.finish();
    for e in dicom_errors {
        use volbrick_source::SourceError as E;
        let path = match &e {
            E::Io { path, .. }
            | E::BadField { path, .. }
            | E::Malformed { path, .. }
            | E::Unsupported { path, .. }
            | E::Limit { path, .. }
            | E::Corrupt { path, .. } => path.clone(),
            _ => root.clone(),
        };
        let mut it = base(vec![path.clone()], rel(root, &path));
        it.format = "dicom".into();
        it.error = Some(e.to_string());
        it.input_bytes = file_bytes(&it.inputs);
        it.files = it.inputs.clone();
        it.output = name_for(
            o,
            &Fields {
                dir: rel_dir(root, &path),
                name: naming::stem(&path),
                format: "dicom".into(),
                ..Default::default()
            },
            false,
        );
        items.push(it);
    }
    for s in series {
        let localizer = s.slices <= 1 || s.image_type.to_ascii_uppercase().contains("LOCALIZER");
        let dir = common_dir(&s.files);
        if let Some(reason) = &s.not_volume {
            // An image without geometry converts with --keep-2d, one item per file (the file
            // alone is then the input; the reader warns); anything else is reported as no
            // volume.
            let image = s.dims[0] > 0;
            if image && o.flags.keep_2d {
                for (k, f) in s.files.iter().enumerate() {
                    let mut it = base(vec![f.clone()], format!("dicom:{}/{}", s.id, k + 1));
                    it.format = "dicom".into();
                    it.dims = Some([s.dims[0], s.dims[1], 1]);
                    it.components = s.components;
                    it.input_bytes = file_bytes(std::slice::from_ref(f));
                    it.est_bytes = it.input_bytes;
                    let fields = Fields {
                        dir: rel_dir(root, f),
                        name: naming::stem(f),
                        format: "dicom".into(),
                        modality: s.modality.clone(),
                        series_number: s.series_number.clone(),
                        description: s.description.clone(),
                        uid_hash: naming::uid_hash(&it.key),
                    };
                    it.output = name_for(o, &fields, true);
                    it.files = vec![f.clone()];
                    items.push(it);
                }
                continue;
            }
            skipped.push(Skipped {
                path: dir.clone(),
                reason: std::borrow::Cow::Owned(format!("series {}: {reason}", s.id)),
                status: super::report::status::SKIPPED_NOT_VOLUME,
                series: Some(s.id.clone()),
            });
            continue;
        }
        if localizer && o.skip_localizers {
            skipped.push(Skipped {
                path: dir.clone(),
                reason: std::borrow::Cow::Owned(format!(
                    "series {}: a localizer ({} slice{}, ImageType {})",
                    s.id,
                    s.slices,
                    if s.slices == 1 { "" } else { "s" },
                    if s.image_type.is_empty() {
                        "unset"
                    } else {
                        &s.image_type
                    }
                )),
                status: "skipped-localizer",
                series: None,
            });
            continue;
        }
        // an `s3://` folder is a key prefix ending in `/`
        let input = if remote {
            PathBuf::from(format!("{}/", dir.display()))
        } else {
            dir.clone()
        };
        let mut it = base(vec![input], format!("dicom:{}", s.id));
        it.format = "dicom".into();
        it.series = Some(s.id.clone());
        it.flags.series = Some(s.id.clone());
        it.dims = Some(s.dims);
        it.components = s.components;
        it.input_bytes = file_bytes(&s.files);
        it.est_bytes = it.input_bytes;
        if let Some(r) = &s.split_reason {
            it.warnings.push(format!("split series: {r}"));
        }
        if localizer {
            it.warnings.push(format!(
                "localizer: {} slice(s), ImageType {} (--skip-localizers leaves it out)",
                s.slices, s.image_type
            ));
        }
        let fields = Fields {
            dir: rel(root, &dir),
            name: dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            format: "dicom".into(),
            modality: s.modality.clone(),
            series_number: s.series_number.clone(),
            description: s.description.clone(),
            uid_hash: naming::uid_hash(&s.id),
        };
        it.output = name_for(o, &fields, true);
        it.files = s.files;
        items.push(it);
    }
    // Files claimed by an item are not reported as unknown. DICOM items claim only DICOM
    // files, which are never among `other`, so only the other items' files are looked at.
    let claimed: HashSet<&Path> = items
        .iter()
        .filter(|i| i.format != "dicom")
        .flat_map(|i| i.files.iter().map(PathBuf::as_path))
        .collect();
    // A header another item reads as its data (rare) is not an item of its own.
    let claimed_by_other: HashSet<String> = items
        .iter()
        .flat_map(|i| {
            i.files
                .iter()
                .filter(|f| !i.inputs.contains(f))
                .map(|f| rel(root, f))
                .collect::<Vec<_>>()
        })
        .collect();
    let other: Vec<(PathBuf, Kind)> = other
        .into_iter()
        .filter(|(p, _)| !claimed.contains(p.as_path()))
        .collect();
    items.retain(|i| !claimed_by_other.contains(&i.key));
    for (p, k) in other {
        let reason = match k {
            Kind::Data => {
                "data without a header that names it (raw files are batched through \
                           --manifest with dims and type)"
            }
            Kind::Container => "a volbrick container",
            _ => "not a format volbrick reads (no known extension or magic bytes)",
        }
        .into();
        skipped.push(Skipped {
            path: p,
            reason,
            status: "skipped-unknown",
            series: None,
        });
    }
    items.sort_by(|a, b| a.key.cmp(&b.key));
    Ok(WorkList { items, skipped })
}
