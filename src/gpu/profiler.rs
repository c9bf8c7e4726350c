//! Per-stage GPU timings from timestamp queries. Scopes write a timestamp at their start and
//! end; the results are read once a frame's last submit has signalled its fence, so reading
//! them never stalls the queue.

use std::sync::Arc;

use ash::vk;

use super::Context;
use crate::error::{Error, Result, VkContext};

/// One scope's GPU interval, in nanoseconds from the frame's first timestamp.
#[derive(Clone, Debug)]
pub struct ScopeTiming {
    pub name: &'static str,
    pub start_ns: f64,
    pub end_ns: f64,
}

impl ScopeTiming {
    /// The scope's GPU time in milliseconds.
    pub fn ms(&self) -> f64 {
        (self.end_ns - self.start_ns) / 1e6
    }
}

/// A frame's GPU scopes and the host's submit-to-fence time.
#[derive(Clone, Debug, Default)]
pub struct FrameTimings {
    pub scopes: Vec<ScopeTiming>,
    /// Sum over the frame's submits of the host time from vkQueueSubmit to the fence, in ms.
    pub host_submit_ms: f64,
}

impl FrameTimings {
    /// GPU ms per stage name, summed over the scopes of that name, in first-seen order.
    pub fn per_stage(&self) -> Vec<(&'static str, f64)> {
        let mut out: Vec<(&'static str, f64)> = Vec::new();
        for s in &self.scopes {
            match out.iter_mut().find(|(n, _)| *n == s.name) {
                Some((_, ms)) => *ms += s.ms(),
                None => out.push((s.name, s.ms())),
            }
        }
        out
    }
}

/// The timestamp profiler of one frame at a time.
pub struct Profiler {
    ctx: Arc<Context>,
    pool: vk::QueryPool,
    capacity: u32,
    next: u32,
    open: Option<(&'static str, u32)>,
    closed: Vec<(&'static str, u32, u32)>,
    host_submit_ms: f64,
    mask: u64,
}

impl Profiler {
    /// A profiler with room for `max_scopes` scopes per frame. Errors when the queue has no
    /// timestamps.
    pub fn new(ctx: &Arc<Context>, max_scopes: u32) -> Result<Self> {
        let bits = ctx.info.timestamp_valid_bits;
        if bits == 0 {
            return Err(Error::NoDevice(format!(
                "{}: the compute queue has no timestamps, so GPU stages cannot be timed",
                ctx.info.name
            )));
        }
        let capacity = max_scopes * 2;
        // SAFETY: valid device and create info.
        let pool = unsafe {
            ctx.device.create_query_pool(
                &vk::QueryPoolCreateInfo::default()
                    .query_type(vk::QueryType::TIMESTAMP)
                    .query_count(capacity),
                None,
            )
        }
        .vk("vkCreateQueryPool")?;
        let mask = if bits >= 64 {
            u64::MAX
        } else {
            (1u64 << bits) - 1
        };
        let mut p = Profiler {
            ctx: ctx.clone(),
            pool,
            capacity,
            next: 0,
            open: None,
            closed: Vec::new(),
            host_submit_ms: 0.0,
            mask,
        };
        p.begin_frame();
        Ok(p)
    }

    /// Starts a frame: forgets the last frame's scopes and resets the queries (host reset).
    pub fn begin_frame(&mut self) {
        // SAFETY: the last frame's submits have completed, so no query is in use.
        unsafe {
            self.ctx
                .device
                .reset_query_pool(self.pool, 0, self.capacity)
        };
        self.next = 0;
        self.open = None;
        self.closed.clear();
        self.host_submit_ms = 0.0;
    }

    pub(crate) fn open_scope(&self) -> Option<&'static str> {
        self.open.map(|(n, _)| n)
    }

    pub(crate) fn add_host_submit_ms(&mut self, ms: f64) {
        self.host_submit_ms += ms;
    }

    fn timestamp(&mut self, device: &ash::Device, cmd: vk::CommandBuffer) -> Result<u32> {
        if self.next >= self.capacity {
            return Err(Error::Internal(format!(
                "profiler: more than {} scopes in one frame",
                self.capacity / 2
            )));
        }
        let q = self.next;
        self.next += 1;
        // SAFETY: the query was reset in begin_frame and is written once per frame.
        unsafe {
            device.cmd_write_timestamp2(cmd, vk::PipelineStageFlags2::ALL_COMMANDS, self.pool, q)
        };
        Ok(q)
    }

    pub(crate) fn begin(
        &mut self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        name: &'static str,
    ) -> Result<()> {
        if let Some((open, _)) = self.open {
            return Err(Error::Internal(format!(
                "profiler scope {name} opened inside {open}"
            )));
        }
        let q = self.timestamp(device, cmd)?;
        self.open = Some((name, q));
        Ok(())
    }

    pub(crate) fn end(&mut self, device: &ash::Device, cmd: vk::CommandBuffer) -> Result<()> {
        let (name, start) = self
            .open
            .take()
            .ok_or_else(|| Error::Internal("profiler: end without begin".into()))?;
        let end = self.timestamp(device, cmd)?;
        self.closed.push((name, start, end));
        Ok(())
    }

    /// Ends the frame (all its submits have completed) and returns its timings.
    pub fn end_frame(&mut self) -> Result<FrameTimings> {
        let mut ticks = vec![0u64; self.next as usize];
        if self.next > 0 {
            // SAFETY: every query 0..next was written by a completed submit.
            unsafe {
                self.ctx.device.get_query_pool_results(
                    self.pool,
                    0,
                    &mut ticks,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
            }
            .vk("vkGetQueryPoolResults")?;
        }
        let period = self.ctx.info.timestamp_period_ns;
        let base = ticks.iter().map(|t| t & self.mask).min().unwrap_or(0);
        let ns = |q: u32| {
            ((ticks[q as usize] & self.mask).wrapping_sub(base) & self.mask) as f64 * period
        };
        let scopes = self
            .closed
            .iter()
            .map(|&(name, s, e)| ScopeTiming {
                name,
                start_ns: ns(s),
                end_ns: ns(e).max(ns(s)),
            })
            .collect();
        let timings = FrameTimings {
            scopes,
            host_submit_ms: self.host_submit_ms,
        };
        self.begin_frame();
        Ok(timings)
    }
}

impl Drop for Profiler {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // SAFETY: no submit is in flight.
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
    }
}
