//! The wgpu device: adapter selection (Vulkan, Metal or DX12 only, with the adapter's own
//! limits), submissions checked for errors, uploads and read-backs.

use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use wgpu::util::DeviceExt;

use super::{GpuError, GpuResult};

/// What bake.json records about the adapter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
}

/// The device and queue, with the adapter's limits.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub limits: wgpu::Limits,
    pub summary: AdapterSummary,
    /// Errors no scope caught (the default handler would panic) and device loss.
    lost: Arc<Mutex<Option<String>>>,
}

/// The backends lightbake accepts.
pub const BACKENDS: wgpu::Backends = wgpu::Backends::VULKAN
    .union(wgpu::Backends::METAL)
    .union(wgpu::Backends::DX12);

impl GpuContext {
    /// Opens the first high-performance adapter, or says why there is none.
    pub fn new() -> GpuResult<Self> {
        // Some drivers panic while probing; a panic there means "no usable adapter".
        std::panic::catch_unwind(Self::open).unwrap_or_else(|p| Err(GpuError(crate::error::panic_message(&*p))))
    }

    fn open() -> GpuResult<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = BACKENDS;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            // The adapter's real limits: RSM targets need more than the bucketed defaults.
            apply_limit_buckets: false,
        }))
        .map_err(|e| {
            GpuError(format!(
                "no Vulkan, Metal or DX12 adapter ({})",
                adapter_reason(&e.to_string())
            ))
        })?;
        let info = adapter.get_info();
        // The RSM pass writes four Rgba32Float targets: 64 bytes per sample, over the default 32.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lightbake"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError(format!("{}: cannot open the device ({e})", info.name)))?;
        let lost = Arc::new(Mutex::new(None));
        let sink = lost.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            sink.lock().unwrap().get_or_insert_with(|| GpuError::new("device", e).0);
        }));
        let sink = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            sink.lock()
                .unwrap()
                .get_or_insert_with(|| format!("device lost ({reason:?}): {msg}"));
        });
        Ok(GpuContext {
            device,
            queue,
            limits,
            summary: AdapterSummary {
                name: info.name,
                backend: format!("{:?}", info.backend).to_lowercase(),
                device_type: format!("{:?}", info.device_type),
                driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            },
            lost,
        })
    }

    /// The first error the device reported outside a scope, or its loss.
    fn check_lost(&self) -> GpuResult<()> {
        match self.lost.lock().unwrap().clone() {
            Some(e) => Err(GpuError(e)),
            None => Ok(()),
        }
    }

    /// Runs `record` (which creates resources and encodes commands), submits what it encoded
    /// and waits for it, turning any validation, memory or internal error into a `GpuError`.
    pub fn submit<T>(&self, label: &str, record: impl FnOnce(&mut wgpu::CommandEncoder) -> T) -> GpuResult<T> {
        self.check_lost()?;
        let scopes = [
            self.device.push_error_scope(wgpu::ErrorFilter::Validation),
            self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory),
            self.device.push_error_scope(wgpu::ErrorFilter::Internal),
        ];
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        let out = record(&mut encoder);
        self.inject_fault(label, &mut encoder);
        self.queue.submit([encoder.finish()]);
        let waited = self.device.poll(wgpu::PollType::wait_indefinitely());
        let mut first = None;
        for scope in scopes.into_iter().rev() {
            if let Some(e) = pollster::block_on(scope.pop()) {
                first.get_or_insert(e);
            }
        }
        if let Some(e) = first {
            return Err(GpuError::new(label, e));
        }
        waited.map_err(|e| GpuError::new(label, e))?;
        self.check_lost()?;
        Ok(out)
    }

    /// Where a test asks for a fault in submissions with this label (`testing::hooks`), records
    /// a command that is invalid (a clear at an unaligned offset), so the real validation-error
    /// path runs.
    fn inject_fault(&self, label: &str, encoder: &mut wgpu::CommandEncoder) {
        #[cfg(feature = "testing")]
        let fault = crate::testing::hooks::gpu_fault(label);
        #[cfg(not(feature = "testing"))]
        let fault = {
            let _ = label;
            false
        };
        if fault {
            let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fault"),
                size: 16,
                usage: wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            encoder.clear_buffer(&buf, 1, None);
        }
    }

    /// A storage buffer holding `data` (at least 256 bytes, so empty inputs still bind as one
    /// element of any struct the shaders use).
    pub fn storage(&self, label: &str, data: &[u8]) -> GpuResult<wgpu::Buffer> {
        self.fits(label, data.len() as u64)?;
        let mut padded;
        let contents = if data.len() < 256 || !data.len().is_multiple_of(4) {
            padded = data.to_vec();
            padded.resize(data.len().max(256).next_multiple_of(4), 0);
            &padded[..]
        } else {
            data
        };
        Ok(self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        }))
    }

    pub fn uniform(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage: wgpu::BufferUsages::UNIFORM,
        })
    }

    /// An empty storage buffer the shaders write, readable with `read`; passes bind it in
    /// windows, so it is held to the buffer limit, not the binding limit.
    pub fn output(&self, label: &str, size: u64) -> GpuResult<wgpu::Buffer> {
        if size > self.limits.max_buffer_size {
            return Err(GpuError(format!(
                "{label} needs {} MiB, more than the adapter's {} MiB buffer limit",
                size >> 20,
                self.limits.max_buffer_size >> 20
            )));
        }
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        }))
    }

    /// The largest storage buffer one binding may hold.
    pub fn max_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Checks a buffer of `size` bytes against the adapter's binding and buffer limits.
    pub fn fits(&self, label: &str, size: u64) -> GpuResult<()> {
        let max = self.max_binding();
        if size > max {
            return Err(GpuError(format!(
                "{label} needs {} MiB, more than the adapter's {} MiB storage binding limit",
                size >> 20,
                max >> 20
            )));
        }
        Ok(())
    }

    /// Copies `buffer` back to the CPU.
    pub fn read(&self, buffer: &wgpu::Buffer, size: u64) -> GpuResult<Vec<u8>> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: size.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.submit("read-back", |enc| {
            enc.copy_buffer_to_buffer(buffer, 0, &staging, 0, size.max(4).next_multiple_of(4))
        })?;
        self.map(&staging, size)
    }

    /// Maps a MAP_READ buffer and copies out its first `size` bytes.
    pub fn map(&self, staging: &wgpu::Buffer, size: u64) -> GpuResult<Vec<u8>> {
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::new("read-back", e))?;
        rx.recv()
            .map_err(|_| GpuError("read-back: the map callback never ran".into()))?
            .map_err(|e| GpuError::new("read-back", e))?;
        let bytes = slice.get_mapped_range().map_err(|e| GpuError::new("read-back", e))?[..size as usize].to_vec();
        staging.unmap();
        self.check_lost()?;
        Ok(bytes)
    }

    /// A compute pipeline from WGSL source with its layout derived from the shader.
    pub fn compute_pipeline(&self, label: &str, source: &str, entry: &str) -> GpuResult<wgpu::ComputePipeline> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(GpuError::new(label, e)),
            None => Ok(pipeline),
        }
    }

    /// A bind group for group 0 of `layout` with `buffers` at bindings 0, 1, ...
    pub fn bind(&self, layout: &wgpu::BindGroupLayout, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let resources: Vec<wgpu::BindingResource> = buffers.iter().map(|b| b.as_entire_binding()).collect();
        self.bind_resources(layout, resources)
    }

    /// `bind` with any binding resources (windows of buffers among them).
    pub fn bind_resources(
        &self,
        layout: &wgpu::BindGroupLayout,
        resources: Vec<wgpu::BindingResource>,
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = resources
            .into_iter()
            .enumerate()
            .map(|(i, resource)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource,
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries: &entries,
        })
    }
}

/// wgpu's "no adapter" message without the clauses about backends we never asked for.
fn adapter_reason(msg: &str) -> String {
    let clauses: Vec<&str> = msg
        .split([';', ','])
        .map(str::trim)
        .filter(|c| !c.is_empty() && !c.ends_with("not requested") && !c.ends_with("not compiled in"))
        .collect();
    clauses.join("; ")
}
