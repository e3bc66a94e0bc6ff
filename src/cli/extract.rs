//! `volbrick extract`.
use clap::Args;
use std::path::PathBuf;

/// Arguments of `extract`.
#[derive(Args, Debug)]
pub struct ExtractArgs {
    /// The container.
    pub file: PathBuf,
    /// Pyramid level (0 = full resolution).
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// Voxel box X0,Y0,Z0:X1,Y1,Z1 of that level (X1 exclusive); default the whole level.
    #[arg(long, value_parser = parse_region)]
    pub region: Option<([u64; 3], [u64; 3])>,
    /// Output: .raw (voxels only), .nrrd, .nhdr (+ .raw), .mha or .mhd (+ .raw).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Overwrite outputs that exist.
    #[arg(long)]
    pub force: bool,
}

fn parse_region(s: &str) -> Result<([u64; 3], [u64; 3]), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("expected X0,Y0,Z0:X1,Y1,Z1, got `{s}`"))?;
    Ok((super::triple(a)?, super::triple(b)?))
}

/// Runs `extract`.
pub fn run(a: &ExtractArgs) -> anyhow::Result<i32> {
    let h = volbrick::extract::extract(&a.file, a.level, a.region, &a.output, a.force).map_err(
        |e| match e {
            volbrick::extract::ExtractError::Container(c) => anyhow::anyhow!(c.with_file(&a.file)),
            other => anyhow::anyhow!(other.to_string()),
        },
    )?;
    eprintln!(
        "wrote {} ({}×{}×{} {} voxels of level {})",
        a.output.display(),
        h.dims[0],
        h.dims[1],
        h.dims[2],
        h.voxel_type,
        a.level
    );
    Ok(0)
}
