//! A container held in memory: [`MemoryWriter`] is a pyramid sink like the file writer, and the
//! [`MemoryContainer`] it makes answers like the file reader ([`BrickStore`]). `render <scan>`
//! renders through it, and the renderer's tests build their volumes with it, so both see only
//! layouts the format can produce.
//!
//! Bricks are kept as the writer would store them without compression (constant bricks as their
//! voxel), and the header is the one the reader would decode from the file.
use super::header::{decode_header, encode_header, finished_header};
use super::writer::encode_brick;
use super::{format, BrickEntry, BrickStore, Codec, ContainerError, ContainerHeader};
use rayon::prelude::*;
use volbrick_pyramid::{Brick, BrickSink, BuildError, Plan, Summary};
use volbrick_source::{Header, VolumeSource};

/// A finished container in memory.
#[derive(Debug, Clone)]
pub struct MemoryContainer {
    header: ContainerHeader,
    entries: Vec<BrickEntry>,
    payloads: Vec<Vec<u8>>,
}

impl MemoryContainer {
    /// Builds the pyramid of `src` under `plan` into memory; `fields` open the metadata (as for
    /// [`super::ContainerWriter::create`]).
    pub fn build(
        src: &mut dyn VolumeSource,
        plan: &Plan,
        fields: serde_json::Map<String, serde_json::Value>,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<MemoryContainer, BuildError<ContainerError>> {
        let mut sink = MemoryWriter::new(src.header(), fields);
        volbrick_pyramid::build(src, &mut sink, plan, progress)?;
        sink.into_container().map_err(BuildError::Sink)
    }

    /// The header, as a reader of the same container written to a file decodes it.
    pub fn header(&self) -> &ContainerHeader {
        &self.header
    }

    /// The index entry of a brick.
    pub fn brick(&self, level: usize, grid: [u32; 3]) -> Option<&BrickEntry> {
        let i = self.header.plan.brick_index(level, grid)?;
        self.entries.get(i as usize)
    }

    /// Decoded voxels of a brick (ghosts included).
    pub fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<u8>, ContainerError> {
        let i =
            self.header.plan.brick_index(level, grid).ok_or_else(|| {
                ContainerError::Request(format!("no brick {grid:?} at level {level}"))
            })? as usize;
        let e = &self.entries[i];
        if e.codec == format::CODEC_CONSTANT {
            return Ok(e.constant_voxels(self.header.voxel_bytes() as usize));
        }
        Ok(self.payloads[i].clone())
    }
}

impl BrickStore for MemoryContainer {
    fn header(&self) -> &ContainerHeader {
        MemoryContainer::header(self)
    }
    fn brick(&self, level: usize, grid: [u32; 3]) -> Option<&BrickEntry> {
        MemoryContainer::brick(self, level, grid)
    }
    fn read_brick(&self, level: usize, grid: [u32; 3]) -> Result<Vec<u8>, ContainerError> {
        MemoryContainer::read_brick(self, level, grid)
    }
    fn name(&self) -> String {
        "the in-memory container".into()
    }
}

/// The pyramid sink that fills a [`MemoryContainer`].
pub struct MemoryWriter {
    source: Header,
    fields: serde_json::Map<String, serde_json::Value>,
    plan: Option<Plan>,
    slots: Vec<Option<(BrickEntry, Vec<u8>)>>,
    done: Option<MemoryContainer>,
}

impl MemoryWriter {
    /// An empty container for a volume with `source`'s header.
    pub fn new(
        source: &Header,
        fields: serde_json::Map<String, serde_json::Value>,
    ) -> MemoryWriter {
        MemoryWriter {
            source: source.clone(),
            fields,
            plan: None,
            slots: Vec::new(),
            done: None,
        }
    }

    /// The container, once the builder has finished it.
    pub fn into_container(self) -> Result<MemoryContainer, ContainerError> {
        self.done
            .ok_or_else(|| ContainerError::Request("the container was not finished".into()))
    }
}

impl BrickSink for MemoryWriter {
    type Error = ContainerError;

    fn begin(&mut self, plan: &Plan) -> Result<(), ContainerError> {
        if self.plan.is_some() {
            return Err(ContainerError::Request("the plan was given twice".into()));
        }
        self.slots = vec![None; plan.brick_count() as usize];
        self.plan = Some(plan.clone());
        Ok(())
    }

    fn put_bricks(&mut self, bricks: Vec<Brick>) -> Result<(), ContainerError> {
        let plan = self
            .plan
            .as_ref()
            .ok_or_else(|| ContainerError::Request("bricks before the plan".into()))?;
        let vb = self.source.voxel_bytes() as usize;
        let encoded: Vec<(Brick, BrickEntry, Option<Vec<u8>>)> = bricks
            .into_par_iter()
            .map(|b| encode_brick(Codec::None, vb, 1, b))
            .collect();
        for (b, mut e, _) in encoded {
            let slot = plan.brick_index(b.level as usize, b.grid).ok_or_else(|| {
                ContainerError::Request(format!(
                    "brick level {} grid {:?} is outside the plan",
                    b.level, b.grid
                ))
            })? as usize;
            if self.slots[slot].is_some() {
                return Err(ContainerError::Request(format!(
                    "brick level {} grid {:?} written twice",
                    b.level, b.grid
                )));
            }
            e.offset = 0; // no file offsets in memory
            self.slots[slot] = Some((e, b.data));
        }
        Ok(())
    }

    fn finish(&mut self, summary: &Summary) -> Result<(), ContainerError> {
        if let Some(i) = self.slots.iter().position(|e| e.is_none()) {
            return Err(ContainerError::Request(format!(
                "brick index slot {i} was never written"
            )));
        }
        let plan = self
            .plan
            .clone()
            .ok_or_else(|| ContainerError::Request("finished before the plan".into()))?;
        let (entries, payloads): (Vec<BrickEntry>, Vec<Vec<u8>>) = std::mem::take(&mut self.slots)
            .into_iter()
            .flatten()
            .unzip();
        let built = finished_header(
            &self.source,
            plan,
            Codec::None,
            false,
            summary,
            &entries,
            std::mem::take(&mut self.fields),
        )?;
        // What a reader of the file would see: the header block and the metadata as decoded
        // from their bytes (JSON drops what it cannot hold, such as NaN).
        let meta = serde_json::to_vec(&built.metadata)
            .and_then(|b| serde_json::from_slice(&b))
            .map_err(|e| ContainerError::Request(e.to_string()))?;
        let (header, _) = decode_header(
            &encode_header(&built),
            built.format_major,
            format::VERSION_MINOR,
            meta,
        )?;
        self.done = Some(MemoryContainer {
            header,
            entries,
            payloads,
        });
        Ok(())
    }
}
