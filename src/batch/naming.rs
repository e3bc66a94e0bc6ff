//! Output names: built from a template and the item's stable identity, never from the order of
//! discovery.
//!
//! Template fields (docs/batch.md):
//! - `{dir}`: the input's folder relative to ROOT (for a DICOM series, the deepest folder that
//!   holds all its files), so OUT_DIR mirrors ROOT;
//! - `{name}`: the input's file name without its format extension (a folder's name for a
//!   folder input);
//! - `{format}`: the reader (`dicom`, `nrrd`, `metaimage`, `nifti`, `tiff`, `raw`);
//! - `{modality}`, `{series_number}`, `{description}`: DICOM attributes (empty otherwise);
//! - `{uid_hash}`: 8 hex digits of the xxh3 hash of the DICOM series id (empty otherwise).
//!
//! No field carries patient-identifying attributes. Each field is made file-name safe
//! (anything but letters, digits, `.`, `+` and `-` becomes `_`); empty path parts are dropped.
use std::path::{Path, PathBuf};

/// The default template: DICOM series by modality, series number, description and a UID hash;
/// files by their own name, each in the folder that mirrors the input's.
pub const DEFAULT_TEMPLATE: &str = "{dir}/{modality}_{series_number}_{description}_{uid_hash}";
/// The default template for inputs that are not DICOM series.
pub const DEFAULT_FILE_TEMPLATE: &str = "{dir}/{name}";

/// The fields of one item.
#[derive(Debug, Clone, Default)]
pub struct Fields {
    /// `{dir}`.
    pub dir: String,
    /// `{name}`.
    pub name: String,
    /// `{format}`.
    pub format: String,
    /// `{modality}`.
    pub modality: String,
    /// `{series_number}`.
    pub series_number: String,
    /// `{description}`.
    pub description: String,
    /// `{uid_hash}`.
    pub uid_hash: String,
}

/// 8 hex digits identifying a series id.
pub fn uid_hash(id: &str) -> String {
    format!("{:08x}", xxhash_rust::xxh3::xxh3_64(id.as_bytes()) >> 32)
}

fn safe(s: &str) -> String {
    let mut out = String::new();
    for ch in s.trim().chars() {
        let ok = ch.is_ascii_alphanumeric() || matches!(ch, '.' | '+' | '-');
        let c = if ok { ch } else { '_' };
        if c == '_' && out.ends_with('_') {
            continue;
        }
        out.push(c);
    }
    out.trim_matches('_').to_string()
}

/// Checks a template: only known fields, balanced braces.
pub fn check_template(t: &str) -> Result<(), String> {
    let mut rest = t;
    while let Some(i) = rest.find('{') {
        let Some(j) = rest[i..].find('}') else {
            return Err(format!("--name `{t}`: `{{` without `}}`"));
        };
        let field = &rest[i + 1..i + j];
        if !matches!(
            field,
            "dir" | "name" | "format" | "modality" | "series_number" | "description" | "uid_hash"
        ) {
            return Err(format!(
                "--name `{t}`: unknown field `{{{field}}}` (fields: dir, name, format, modality, \
                 series_number, description, uid_hash)"
            ));
        }
        rest = &rest[i + j + 1..];
    }
    if rest.contains('}') {
        return Err(format!("--name `{t}`: `}}` without `{{`"));
    }
    Ok(())
}

/// Expands `template` for `f` into a relative path ending `.vbk`.
pub fn expand(template: &str, f: &Fields) -> PathBuf {
    let mut s = template.to_string();
    for (k, v) in [
        ("{name}", &f.name),
        ("{format}", &f.format),
        ("{modality}", &f.modality),
        ("{series_number}", &f.series_number),
        ("{description}", &f.description),
        ("{uid_hash}", &f.uid_hash),
    ] {
        s = s.replace(k, &safe(v));
    }
    // `{dir}` keeps its slashes; each of its parts is made safe below.
    s = s.replace("{dir}", &f.dir);
    let mut out = PathBuf::new();
    let parts: Vec<String> = s
        .split('/')
        .map(safe)
        .filter(|p| !p.is_empty() && p != "." && p != "..")
        .collect();
    for p in &parts {
        out.push(p);
    }
    if parts.is_empty() {
        out.push("unnamed");
    }
    let mut name = out.into_os_string();
    name.push(".vbk");
    PathBuf::from(name)
}

/// The file name of `p` without its format extension (`a.nii.gz` → `a`).
pub fn stem(p: &Path) -> String {
    let n = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = n.to_ascii_lowercase();
    for ext in [
        ".ome.zarr",
        ".zarr",
        ".nii.gz",
        ".nrrd",
        ".nhdr",
        ".mha",
        ".mhd",
        ".nii",
        ".hdr",
        ".tiff",
        ".tif",
        ".raw",
        ".dcm",
    ] {
        if lower.ends_with(ext) && lower.len() > ext.len() {
            return n[..n.len() - ext.len()].to_string();
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_safe_and_stable() {
        let f = Fields {
            dir: "a b/c".into(),
            modality: "CT".into(),
            series_number: "3".into(),
            description: "Head/Neck  1.0 mm".into(),
            uid_hash: "0123abcd".into(),
            ..Default::default()
        };
        assert_eq!(
            expand(DEFAULT_TEMPLATE, &f),
            PathBuf::from("a_b/c/CT_3_Head_Neck_1.0_mm_0123abcd.vbk")
        );
        let g = Fields {
            name: "x".into(),
            ..Default::default()
        };
        assert_eq!(expand(DEFAULT_FILE_TEMPLATE, &g), PathBuf::from("x.vbk"));
        assert!(check_template("{dir}/{bogus}").is_err());
        assert_eq!(stem(Path::new("d/a.nii.gz")), "a");
        assert_eq!(stem(Path::new("d/cells.ome.zarr")), "cells");
        assert_eq!(stem(Path::new("d/plain.ZARR")), "plain");
    }
}
