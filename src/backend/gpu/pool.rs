//! The storage buffer pool: buffers are handed out by size class and come back when the last
//! tensor holding them is dropped, so that a repeated forward pass allocates nothing new.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Usage of every pooled buffer: kernel storage and both ends of copies.
const USAGE: wgpu::BufferUsages =
    wgpu::BufferUsages::STORAGE.union(wgpu::BufferUsages::COPY_SRC).union(wgpu::BufferUsages::COPY_DST);

/// Free buffers by size class, and the bytes allocated on the device so far.
pub struct BufferPool {
    device: wgpu::Device,
    free: Mutex<HashMap<u64, Vec<wgpu::Buffer>>>,
    allocated: AtomicU64,
}

/// A buffer on loan from the pool; it returns there when dropped.
pub struct PooledBuffer {
    buffer: Option<wgpu::Buffer>,
    class: u64,
    pool: Arc<BufferPool>,
}

/// The size class of a request: 256-byte granules below 4 KiB, then steps of 1/8 of the
/// power of two below the size, so that no buffer is more than 12.5 % larger than asked.
pub fn size_class(bytes: u64) -> u64 {
    let bytes = bytes.max(16);
    if bytes <= 4096 {
        return bytes.div_ceil(256) * 256;
    }
    let step = 1u64 << (63 - bytes.leading_zeros() - 3);
    bytes.div_ceil(step) * step
}

impl BufferPool {
    /// An empty pool on `device`.
    pub fn new(device: wgpu::Device) -> Arc<Self> {
        Arc::new(BufferPool { device, free: Mutex::new(HashMap::new()), allocated: AtomicU64::new(0) })
    }

    /// A buffer of at least `bytes` bytes, reused when one of its class is free.
    pub fn alloc(self: &Arc<Self>, bytes: u64) -> PooledBuffer {
        let class = size_class(bytes);
        let reused = self.free.lock().ok().and_then(|mut f| f.get_mut(&class).and_then(Vec::pop));
        let buffer = reused.unwrap_or_else(|| {
            self.allocated.fetch_add(class, Ordering::Relaxed);
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ssgd tensor"),
                size: class,
                usage: USAGE,
                mapped_at_creation: false,
            })
        });
        PooledBuffer { buffer: Some(buffer), class, pool: self.clone() }
    }

    /// Bytes of device memory the pool has allocated (free and in use).
    pub fn allocated_bytes(&self) -> u64 {
        self.allocated.load(Ordering::Relaxed)
    }
}

impl PooledBuffer {
    /// The wgpu buffer.
    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("buffer present until drop")
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let (Some(b), Ok(mut free)) = (self.buffer.take(), self.pool.free.lock()) {
            free.entry(self.class).or_default().push(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::size_class;

    #[test]
    fn size_classes_bound_waste() {
        assert_eq!(size_class(1), 256);
        assert_eq!(size_class(4096), 4096);
        assert_eq!(size_class(4097), 4608);
        for s in [5000u64, 65_537, 1 << 20, 3_000_001] {
            let c = size_class(s);
            assert!(c >= s && (c as f64) <= s as f64 * 1.125 + 1.0, "{s} -> {c}");
        }
    }
}
