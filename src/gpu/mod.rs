//! Host side of the WGSL kernels: adapter choice, device, pipelines and buffers.
//!
//! f64 kernels need `Features::SHADER_F64` (lavapipe, Mesa's software Vulkan, has it; the GL
//! llvmpipe adapter does not). Without such an adapter the engine uses the CPU path.

use bytemuck::Pod;

pub mod snap_fit;
pub mod step;

/// What an adapter is and whether it can run the f64 kernels.
#[derive(Debug, Clone, PartialEq)]
pub struct AdapterSummary {
    /// Adapter name.
    pub name: String,
    /// Discrete, integrated, virtual, CPU or other.
    pub device_type: String,
    /// Vulkan, Metal, DX12 or GL.
    pub backend: String,
    /// Whether it has `SHADER_F64`.
    pub shader_f64: bool,
    /// Largest workgroup memory (bytes).
    pub max_workgroup_storage: u32,
    /// Largest storage-buffer binding (bytes).
    pub max_storage_binding: u64,
}

/// The step kernel's storage bindings (kernels/step.wgsl: params, state, node planes, row
/// planes, trace, books, history, series, node flags): one more than wgpu's default limit of
/// 8, so the adapter must offer them (lavapipe offers far more); one with fewer is passed over.
pub const STEP_STORAGE_BINDINGS: u32 = 9;

/// Why no GPU context could be made.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all.
    #[error("no GPU adapter found (WGPU_BACKEND selects the backends tried)")]
    NoAdapter,
    /// Adapters, but none with `SHADER_F64` and [`STEP_STORAGE_BINDINGS`] storage buffers.
    #[error(
        "no adapter with SHADER_F64 (f64 kernels) and {n} storage buffers per shader stage; found: {0}",
        n = STEP_STORAGE_BINDINGS
    )]
    NoF64(String),
    /// The device could not be made.
    #[error("request_device: {0}")]
    Device(String),
    /// A kernel does not fit the device (or does not parse).
    #[error("kernel {0}")]
    Kernel(String),
    /// Mapping a result buffer failed.
    #[error("reading results back: {0}")]
    Readback(String),
    /// A run does not fit the adapter's buffers.
    #[error("{0}")]
    TooLarge(String),
    /// A setting the kernels are not built for.
    #[error("{0}")]
    Setting(String),
}

fn instance() -> wgpu::Instance {
    // Honours WGPU_BACKEND (CI: vulkan, i.e. lavapipe).
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn summary(a: &wgpu::Adapter) -> AdapterSummary {
    let info = a.get_info();
    let limits = a.limits();
    AdapterSummary {
        name: info.name,
        device_type: format!("{:?}", info.device_type),
        backend: format!("{:?}", info.backend),
        shader_f64: a.features().contains(wgpu::Features::SHADER_F64),
        max_workgroup_storage: limits.max_compute_workgroup_storage_size,
        max_storage_binding: limits.max_storage_buffer_binding_size,
    }
}

/// Every adapter the instance finds.
pub fn adapters() -> Vec<AdapterSummary> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(summary)
        .collect()
}

/// The WGSL sources, for validation. The step and snap-fit kernels are each joined after
/// kernels/common.wgsl (what both need, written once): these are the joined sources.
pub const KERNELS: [(&str, &str); 2] = [
    (
        "step.wgsl",
        concat!(
            include_str!("../../kernels/common.wgsl"),
            include_str!("../../kernels/step.wgsl")
        ),
    ),
    (
        "snap_fit.wgsl",
        concat!(
            include_str!("../../kernels/common.wgsl"),
            include_str!("../../kernels/snap_fit.wgsl")
        ),
    ),
];

/// Workgroup memory a kernel may use (bytes): the 32 KiB that lavapipe and most GPUs offer.
/// wgpu does not check a kernel's workgroup memory against the device's limit (lavapipe ran a
/// 64 KiB kernel, GL failed with an error that escaped error scopes), so we do.
pub const WORKGROUP_MEMORY_BUDGET: u32 = 32 * 1024;

/// A WGSL source parsed and validated with its override constants set to `constants` (those
/// not named keep their defaults), as a pipeline compiled with them sees it.
pub fn with_overrides(source: &str, constants: &[(&str, f64)]) -> Result<naga::Module, String> {
    let parsed = naga::front::wgsl::parse_str(source).map_err(|e| e.to_string())?;
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&parsed)
    .map_err(|e| format!("{e:?}"))?;
    let constants: naga::back::PipelineConstants =
        constants.iter().map(|&(k, v)| (k.to_string(), v)).collect();
    let (module, _) =
        naga::back::pipeline_constants::process_overrides(&parsed, &info, None, &constants)
            .map_err(|e| format!("{e:?}"))?;
    Ok(module.into_owned())
}

/// Bytes of `var<workgroup>` storage a WGSL source declares (all entry points together), with
/// its override constants set to `constants` ([`with_overrides`]: arrays sized by `WG` take
/// the workgroup size given).
pub fn workgroup_bytes(source: &str, constants: &[(&str, f64)]) -> Result<u32, String> {
    let module = with_overrides(source, constants)?;
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .map_err(|e| format!("{e:?}"))?;
    Ok(module
        .global_variables
        .iter()
        .filter(|(_, g)| g.space == naga::AddressSpace::WorkGroup)
        .map(|(_, g)| layouter[g.ty].size)
        .sum())
}

/// Checks a kernel's workgroup memory, with its override constants set to `constants`, against
/// the budget and the adapter's limit.
pub fn check_workgroup_memory(
    name: &str,
    source: &str,
    constants: &[(&str, f64)],
    limit: u32,
) -> Result<u32, GpuError> {
    let bytes =
        workgroup_bytes(source, constants).map_err(|e| GpuError::Kernel(format!("{name}: {e}")))?;
    let allowed = WORKGROUP_MEMORY_BUDGET.min(limit);
    if bytes > allowed {
        return Err(GpuError::Kernel(format!(
            "{name}: {bytes} bytes of workgroup memory, allowed {allowed} (budget {WORKGROUP_MEMORY_BUDGET}, adapter {limit})"
        )));
    }
    Ok(bytes)
}

/// What a buffer's `map_async` reports when it is done.
type MapDone = std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>;

/// Dispatches queued between two readbacks on a hardware adapter: the device steps on while
/// the host would otherwise wait for each round trip (not yet measured on a GPU). A software
/// adapter, which runs a dispatch for much longer than a round trip, reads after each.
pub const HARDWARE_DISPATCHES_PER_READ: u32 = 4;

/// Readbacks counted by a context ([`GpuContext::readbacks`]).
#[derive(Debug, Default)]
struct Readbacks {
    states: std::sync::atomic::AtomicU64,
    books: std::sync::atomic::AtomicU64,
}

/// What [`GpuContext::readbacks`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadbackCounts {
    /// Readbacks of a batch's state block (64 bytes per run), one per group of dispatches.
    pub states: u64,
    /// Runs' bookkeeping read ([`step::Book`], 480 bytes each): only of runs found ended.
    pub books: u64,
}

/// A device with `SHADER_F64` and the pipelines, set up once.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The adapter in use.
    pub adapter: AdapterSummary,
    limits: wgpu::Limits,
    /// kernels/step.wgsl, compiled into one pipeline per [`step::StepVariant`] as batches
    /// need them.
    step_module: wgpu::ShaderModule,
    /// One pipeline per variant and workgroup size.
    #[allow(clippy::type_complexity)]
    step_pipelines: std::sync::Mutex<
        std::collections::HashMap<(step::StepVariant, u32), wgpu::ComputePipeline>,
    >,
    snap_fit: wgpu::ComputePipeline,
    /// Whether the kernels count their loop trips (`COUNT_TRIPS`, kernels/common.wgsl): only
    /// a software adapter's loop limiter needs it.
    count_trips: bool,
    /// Whether the step pipelines count their plane traffic (`COUNT_TRAFFIC`).
    count_traffic: bool,
    /// Dispatches queued between two readbacks of the runs' states.
    dispatches_per_read: u32,
    /// Whether the next group of dispatches is queued before the last one is read.
    pipelined: bool,
    /// What the batches have read back so far ([`GpuContext::readbacks`]).
    readbacks: Readbacks,
    /// The solve's chunk count where it is set ([`GpuContext::set_chunks`]; 0: the rule).
    chunks: std::sync::atomic::AtomicU32,
    /// The workgroup size where it is set ([`GpuContext::set_workgroup_size`]; 0: the rule).
    workgroup_size: std::sync::atomic::AtomicU32,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.adapter)
            .finish_non_exhaustive()
    }
}

impl GpuContext {
    /// Whether the kernels count their loop trips (a software adapter's loop limiter).
    pub fn counts_trips(&self) -> bool {
        self.count_trips
    }

    /// Compiles the step pipelines with the traffic count (`Book::traffic`, the model in
    /// docs/gpu.md) or without it (the default); pipelines compiled before are dropped.
    pub fn set_traffic_counting(&mut self, on: bool) {
        if on != self.count_traffic {
            self.count_traffic = on;
            self.step_pipelines
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clear();
        }
    }

    /// Dispatches queued between two readbacks of the runs' states (1 on a software adapter,
    /// [`HARDWARE_DISPATCHES_PER_READ`] on a hardware one).
    pub fn dispatches_per_read(&self) -> u32 {
        self.dispatches_per_read
    }

    /// The chunk count of the partitioned solve for the runs set up from now on: `Some(k)`
    /// takes at most `k` chunks per run (1 to 64; fewer where a chunk would have no interior
    /// row: `step::partition_into`), `None` the rule of `step::partition` (about `sqrt(n)`). For
    /// `atwood bench --gpu --chunks`; the runs compute the same to round-off.
    pub fn set_chunks(&self, chunks: Option<u32>) {
        self.chunks
            .store(chunks.unwrap_or(0), std::sync::atomic::Ordering::Relaxed);
    }

    /// The chunk count set by [`GpuContext::set_chunks`].
    pub fn chunks(&self) -> Option<u32> {
        Some(self.chunks.load(std::sync::atomic::Ordering::Relaxed)).filter(|&k| k > 0)
    }

    /// Whether a batch queues its next group of dispatches before it reads the state after the
    /// last one (double-buffered: the device steps while the host reads and decides; on by
    /// default). The runs compute the same either way.
    pub fn pipelined(&self) -> bool {
        self.pipelined
    }

    /// Sets [`GpuContext::pipelined`].
    pub fn set_pipelined(&mut self, on: bool) {
        self.pipelined = on;
    }

    /// What the batches run on this context have read back so far: the state block after each
    /// group of dispatches, and the bookkeeping of the runs found ended.
    pub fn readbacks(&self) -> ReadbackCounts {
        let get = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
        ReadbackCounts {
            states: get(&self.readbacks.states),
            books: get(&self.readbacks.books),
        }
    }

    /// The workgroup size of the batches set up from now on: `Some(w)` takes `w` invocations
    /// per run (one of [`step::WORKGROUP_SIZES`]), `None` the rule of
    /// [`GpuContext::batch_workgroup_size`]. For `atwood bench --gpu --workgroup-sizes` and the
    /// tests; the runs compute the same to round-off.
    pub fn set_workgroup_size(&self, wg: Option<u32>) -> Result<(), GpuError> {
        if let Some(w) = wg.filter(|w| !step::WORKGROUP_SIZES.contains(w)) {
            return Err(GpuError::Setting(format!(
                "a workgroup size of {w} invocations: allowed are {:?}",
                step::WORKGROUP_SIZES
            )));
        }
        self.workgroup_size
            .store(wg.unwrap_or(0), std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }

    /// The workgroup size set by [`GpuContext::set_workgroup_size`].
    pub fn workgroup_size(&self) -> Option<u32> {
        Some(
            self.workgroup_size
                .load(std::sync::atomic::Ordering::Relaxed),
        )
        .filter(|&w| w > 0)
    }

    /// Sets [`GpuContext::dispatches_per_read`] (at least 1).
    pub fn set_dispatches_per_read(&mut self, k: u32) {
        self.dispatches_per_read = k.max(1);
    }

    /// The first adapter with `SHADER_F64`, software adapters included.
    pub fn new() -> Result<GpuContext, GpuError> {
        Self::with_options(true)
    }

    /// The first adapter with `SHADER_F64` (hardware before software); software adapters
    /// (device type CPU, such as lavapipe) only with `software`.
    pub fn with_options(software: bool) -> Result<GpuContext, GpuError> {
        Self::open(software, None)
    }

    /// The first adapter with `SHADER_F64`, software adapters included, with the kernels'
    /// loop-trip counting on or off whatever the adapter (by default it is on only for a
    /// software adapter): for comparing the two builds of the kernels. Off on a software
    /// adapter, only runs whose dispatches stay below its loop limit are right.
    pub fn with_trip_counting(count_trips: bool) -> Result<GpuContext, GpuError> {
        Self::open(true, Some(count_trips))
    }

    fn open(software: bool, count_trips: Option<bool>) -> Result<GpuContext, GpuError> {
        let inst = instance();
        let mut all = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        if all.is_empty() {
            return Err(GpuError::NoAdapter);
        }
        let is_soft = |a: &wgpu::Adapter| a.get_info().device_type == wgpu::DeviceType::Cpu;
        all.sort_by_key(is_soft);
        let Some(adapter) = all.iter().find(|a| {
            a.features().contains(wgpu::Features::SHADER_F64)
                && a.limits().max_storage_buffers_per_shader_stage >= STEP_STORAGE_BINDINGS
                && (software || !is_soft(a))
        }) else {
            let names: Vec<String> = all
                .iter()
                .map(|a| {
                    let i = a.get_info();
                    format!("{} ({:?})", i.name, i.device_type)
                })
                .collect();
            let only = if software {
                ""
            } else {
                " (software adapters are taken only with --backend gpu)"
            };
            return Err(GpuError::NoF64(format!("{}{only}", names.join(", "))));
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("atwood device"),
            required_features: wgpu::Features::SHADER_F64,
            // The adapter's own limits: batches are sized from them.
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        // The step kernel at each workgroup size it may be compiled for; the fit at its one.
        let storage = adapter.limits().max_compute_workgroup_storage_size;
        for wg in step::WORKGROUP_SIZES {
            check_workgroup_memory(KERNELS[0].0, KERNELS[0].1, &[("WG", wg as f64)], storage)?;
        }
        check_workgroup_memory(KERNELS[1].0, KERNELS[1].1, &[], storage)?;
        let module = |(file, src): (&str, &str)| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(file),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            })
        };
        let count_trips = count_trips.unwrap_or(is_soft(adapter));
        let pipeline = |kernel: (&str, &str), entry: &str| {
            let module = module(kernel);
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &[("COUNT_TRIPS", f64::from(u8::from(count_trips)))],
                    ..Default::default()
                },
                cache: None,
            })
        };
        let step_module = module(KERNELS[0]);
        let snap_fit = pipeline(KERNELS[1], "snap_fit");
        Ok(GpuContext {
            device,
            queue,
            adapter: summary(adapter),
            limits: adapter.limits(),
            step_module,
            step_pipelines: Default::default(),
            snap_fit,
            count_trips,
            count_traffic: false,
            chunks: Default::default(),
            workgroup_size: Default::default(),
            pipelined: true,
            readbacks: Default::default(),
            dispatches_per_read: if is_soft(adapter) {
                1
            } else {
                HARDWARE_DISPATCHES_PER_READ
            },
        })
    }

    /// The step kernel's pipeline for `variant` (compiled once, on first use; a pipeline that
    /// fails to compile is an error, not a panic mid-sweep).
    pub(crate) fn step_pipeline(
        &self,
        variant: step::StepVariant,
        wg: u32,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let mut cache = self
            .step_pipelines
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cache.get(&(variant, wg)) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("step"),
                layout: None,
                module: &self.step_module,
                entry_point: Some("step"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &variant.constants(self.count_trips, self.count_traffic, wg),
                    ..Default::default()
                },
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(format!(
                "the step kernel's pipeline {variant:?} at {wg} invocations did not compile: {e}"
            )));
        }
        cache.insert((variant, wg), pipeline.clone());
        Ok(pipeline)
    }

    /// A storage buffer holding `bytes` (also copied from and to).
    fn storage_buffer(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// A mappable buffer of `size` bytes that results are copied into.
    fn readback_buffer(&self, label: &str, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Waits for the queue and reads a mappable buffer back whole.
    fn read<T: Pod>(&self, buf: &wgpu::Buffer) -> Result<Vec<T>, GpuError> {
        self.read_slice(buf, buf.size())
    }

    /// Waits for the queue and reads the first `len` bytes of a mappable buffer.
    fn read_slice<T: Pod>(&self, buf: &wgpu::Buffer, len: u64) -> Result<Vec<T>, GpuError> {
        let rx = Self::map(buf, len);
        self.wait()?;
        Self::take(buf, len, rx)
    }

    /// Asks for the first `len` bytes of `buf` to be mapped; the receiver says when.
    fn map(buf: &wgpu::Buffer, len: u64) -> MapDone {
        let (tx, rx) = std::sync::mpsc::channel();
        buf.slice(..len).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        rx
    }

    /// Waits until submission `index` has run (and the mappings asked for after it are done).
    fn wait_for(&self, index: wgpu::SubmissionIndex) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| GpuError::Readback(e.to_string()))
    }

    /// Waits until the queue is idle (and the mappings asked for are done).
    fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Readback(e.to_string()))
    }

    /// The mapped bytes of `buf` as `T`s, then unmaps it.
    fn take<T: Pod>(buf: &wgpu::Buffer, len: u64, done: MapDone) -> Result<Vec<T>, GpuError> {
        done.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let slice = buf.slice(..len);
        let out = {
            let data = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            bytemuck::cast_slice::<u8, T>(&data).to_vec()
        };
        buf.unmap();
        Ok(out)
    }
}

impl GpuContext {
    /// A bind group for group 0 of `pipeline` with the whole of `buffers[i]` at binding `i`.
    fn bind_group(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let entries: Vec<_> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// An encoder holding one compute pass: `workgroups` workgroups of `pipeline` with `bind`.
    /// The caller adds its copies and submits.
    fn one_pass(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        workgroups: usize,
    ) -> wgpu::CommandEncoder {
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        self.add_pass(&mut enc, label, pipeline, bind, workgroups);
        enc
    }

    /// Adds to `enc` a compute pass of `workgroups` workgroups of `pipeline` with `bind`
    /// (each pass sees the writes of the passes before it).
    fn add_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        workgroups: usize,
    ) {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(label),
            timestamp_writes: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.dispatch_workgroups(workgroups as u32, 1, 1);
    }

    /// The whole of `buf` as `T`s, copied out through a mappable buffer.
    fn read_whole<T: Pod>(&self, buf: &wgpu::Buffer) -> Result<Vec<T>, GpuError> {
        let rb = self.readback_buffer("readback", buf.size());
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(buf, 0, &rb, 0, buf.size());
        self.queue.submit([enc.finish()]);
        self.read(&rb)
    }
}
