//! Buffers that grow on demand, and the store of uploaded maps.

use cavenav_core::CaveMap;

use crate::device::Gpu;
use crate::error::GpuError;
use crate::layout::{map_words, pack_cells, MAP_INFO_WORDS};

/// A buffer that is replaced by a larger one when a request does not fit.
#[derive(Debug)]
pub(crate) struct Growable {
    what: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
}

impl Growable {
    /// A buffer of `bytes` to start with, or of the device's limit if that is smaller (it
    /// grows on demand; a request above the limit fails then, naming it).
    pub(crate) fn new(gpu: &Gpu, what: &'static str, usage: wgpu::BufferUsages, bytes: u64) -> Result<Self, GpuError> {
        let bytes = bytes.min(gpu.buffer_limit(usage) & !3);
        Ok(Self { what, usage, buffer: gpu.buffer(what, bytes, usage)? })
    }

    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    /// Makes room for `bytes`; true when the buffer was replaced (bind groups must be rebuilt,
    /// the old contents are gone). Grows by doubling, within the device's limits.
    pub(crate) fn reserve(&mut self, gpu: &Gpu, bytes: u64) -> Result<bool, GpuError> {
        if bytes <= self.buffer.size() {
            return Ok(false);
        }
        let doubled = (self.buffer.size() * 2).max(bytes);
        // Ask for the doubled size when the limits allow it, else for exactly what is needed.
        let buffer = match gpu.buffer(self.what, doubled, self.usage) {
            Ok(b) => b,
            Err(GpuError::TooLarge { .. } | GpuError::OutOfMemory { .. }) => {
                gpu.buffer(self.what, bytes, self.usage)?
            }
            Err(e) => return Err(e),
        };
        self.buffer = buffer;
        Ok(true)
    }
}

/// One map slot: where its cells live in the cell buffer and the map last uploaded there (kept
/// to re-pack on growth and to skip uploads of unchanged maps).
#[derive(Debug, Clone)]
struct MapSlot {
    offset: usize,
    capacity: usize,
    map: CaveMap,
}

/// Every uploaded map: a cell buffer (2 bits per cell) and a table of `MapInfo` records.
#[derive(Debug)]
pub(crate) struct MapStore {
    cells: Growable,
    info: Growable,
    slots: Vec<Option<MapSlot>>,
    /// Words of the cell buffer in use (regions are appended; growth re-packs them).
    used: usize,
    scratch: Vec<u32>,
}

impl MapStore {
    pub(crate) fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        Ok(Self {
            cells: Growable::new(gpu, "map cells", usage, 1 << 16)?,
            info: Growable::new(gpu, "map table", usage, 1 << 12)?,
            slots: Vec::new(),
            used: 0,
            scratch: Vec::new(),
        })
    }

    pub(crate) fn cells(&self) -> &wgpu::Buffer {
        self.cells.buffer()
    }

    pub(crate) fn info(&self) -> &wgpu::Buffer {
        self.info.buffer()
    }

    /// True when `slot` holds a map.
    pub(crate) fn has(&self, slot: u32) -> bool {
        self.slots.get(slot as usize).is_some_and(Option::is_some)
    }

    /// True when `slot` holds exactly `map`.
    pub(crate) fn holds(&self, slot: u32, map: &CaveMap) -> bool {
        self.slots.get(slot as usize).and_then(Option::as_ref).is_some_and(|s| s.map == *map)
    }

    /// Number of slots (holding a map or not).
    pub(crate) fn len(&self) -> usize {
        self.slots.len()
    }

    /// Uploads `map` into `slot`. Returns true when a buffer was replaced (bind groups must be
    /// rebuilt).
    pub(crate) fn upload(&mut self, gpu: &Gpu, slot: u32, map: &CaveMap) -> Result<bool, GpuError> {
        let slot = slot as usize;
        if map.width() == 0 || map.height() == 0 {
            return Err(GpuError::BadRequest(format!("map for slot {slot} has no cells")));
        }
        if self.slots.len() <= slot {
            self.slots.resize(slot + 1, None);
        }
        let words = map_words(map.width(), map.height());
        let mut replaced = false;
        let mut relaid = false;
        let fits = self.slots[slot].as_ref().is_some_and(|s| s.capacity >= words);
        if !fits {
            self.slots[slot] = None;
            let needed = (self.used + words) as u64 * 4;
            if needed > self.cells.buffer().size() {
                // Re-pack every live map compactly (into a larger buffer if they still do not fit).
                let live: usize = self.slots.iter().flatten().map(|s| map_words(s.map.width(), s.map.height())).sum();
                replaced = self.cells.reserve(gpu, (live + words) as u64 * 4)?;
                relaid = true;
                self.used = 0;
                for s in self.slots.iter_mut().flatten() {
                    s.capacity = map_words(s.map.width(), s.map.height());
                    s.offset = self.used;
                    self.used += s.capacity;
                }
            }
            let offset = self.used;
            self.used += words;
            self.slots[slot] = Some(MapSlot { offset, capacity: words, map: map.clone() });
        } else if let Some(s) = self.slots[slot].as_mut() {
            s.map.clone_from(map);
        }
        let info_bytes = (self.slots.len() * MAP_INFO_WORDS * 4) as u64;
        replaced |= self.info.reserve(gpu, info_bytes)?;
        if replaced || relaid {
            self.write_all(gpu);
        } else {
            self.write_slot(gpu, slot);
        }
        Ok(replaced)
    }

    fn write_slot(&mut self, gpu: &Gpu, slot: usize) {
        let Some(s) = self.slots[slot].as_ref() else { return };
        let words = map_words(s.map.width(), s.map.height());
        self.scratch.resize(words, 0);
        pack_cells(&s.map, &mut self.scratch);
        gpu.queue.write_buffer(self.cells.buffer(), s.offset as u64 * 4, bytemuck::cast_slice(&self.scratch));
        let info = [s.offset as u32, s.map.width(), s.map.height(), 0];
        gpu.queue.write_buffer(self.info.buffer(), (slot * MAP_INFO_WORDS * 4) as u64, bytemuck::cast_slice(&info));
    }

    fn write_all(&mut self, gpu: &Gpu) {
        let mut info = vec![0u32; self.slots.len() * MAP_INFO_WORDS];
        for (i, s) in self.slots.iter().enumerate() {
            if let Some(s) = s {
                info[i * MAP_INFO_WORDS..][..3].copy_from_slice(&[s.offset as u32, s.map.width(), s.map.height()]);
            }
        }
        gpu.queue.write_buffer(self.info.buffer(), 0, bytemuck::cast_slice(&info));
        for slot in 0..self.slots.len() {
            if self.slots[slot].is_some() {
                self.write_slot(gpu, slot);
            }
        }
    }
}
