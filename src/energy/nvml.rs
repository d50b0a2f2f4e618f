//! NVIDIA GPUs through NVML, loaded at run time (`libnvidia-ml.so.1`) so that machines
//! without the library build and run unaffected.
//!
//! Volta and newer GPUs keep a total energy counter (`nvmlDeviceGetTotalEnergyConsumption`,
//! millijoules since the driver loaded); older ones report only power
//! (`nvmlDeviceGetPowerUsage`, milliwatts), which the sampler integrates. Where the GPU unit
//! renders on an NVIDIA device, only that GPU is metered ([`GpuMatch`]: found by its PCI bus
//! id, else by its UUID (`nvmlDeviceGetUUID`), else by its name; a GPU that cannot be
//! matched makes the meter unavailable, naming what it looked for and what NVML lists);
//! otherwise every GPU NVML lists is summed. NVML refreshes these values every 20-100 ms,
//! so a single frame's energy is never taken from it: per-frame energy always comes from
//! whole cells, each long enough for ten updates ([`super::domain`]).
//!
//! A board in MIG mode (`nvmlDeviceGetMigMode`, current mode enabled) is split into GPU
//! instances that may run other work: its energy counts them all. The meter says so in its
//! description, caveats and [`Meter::shared`], and its label is marked (`nvml (shared: MIG)`).

use super::{described, Availability, Domain, Meter, Sample};
use libloading::Library;
use std::ffi::{c_char, c_int, c_uint, c_ulonglong, c_void, CStr};
use std::time::Duration;

/// The library loaded.
pub const LIBRARY: &str = "libnvidia-ml.so.1";

/// The GPU that renders, as the GL side knows it: its PCI bus id (`0000:01:00.0`, from the
/// EGL device's DRM node), its device UUID (`EXT_device_persistent_id`, or
/// `GL_EXT_memory_object`'s `GL_DEVICE_UUID_EXT`) and its GL renderer name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GpuMatch {
    pub pci_bus_id: Option<String>,
    /// The device's 16-byte UUID in hex, dashes and a `GPU-` prefix allowed (NVML writes
    /// `GPU-5e7b3b2a-1c2d-...`).
    pub uuid: Option<String>,
    pub name: Option<String>,
}

impl GpuMatch {
    /// Whether NVML's GPU `name` at `bus` (NVML's `domain:bus:device.function` in hex) with
    /// `uuid` is this one: the same bus id when both are known, else the same UUID when
    /// both are known, else one name containing the other.
    fn matches(&self, name: &str, bus: Option<&str>, uuid: Option<&str>) -> bool {
        if let (Some(a), Some(b)) = (&self.pci_bus_id, bus) {
            return same_bus(a, b);
        }
        if let (Some(a), Some(b)) = (&self.uuid, uuid) {
            return same_uuid(a, b);
        }
        match &self.name {
            Some(n) => {
                let (n, name) = (n.to_ascii_lowercase(), name.to_ascii_lowercase());
                !name.is_empty() && (n.contains(&name) || name.contains(&n))
            }
            None => false,
        }
    }
}

/// PCI addresses `domain:bus:device.function` equal as numbers (NVML writes an 8-digit
/// domain, sysfs a 4-digit one).
fn same_bus(a: &str, b: &str) -> bool {
    let parse = |s: &str| -> Option<[u32; 4]> {
        let s = s.trim().trim_end_matches('\0');
        let (rest, func) = s.rsplit_once('.')?;
        let mut parts = rest.split(':').rev();
        let dev = parts.next()?;
        let bus = parts.next()?;
        let dom = parts.next().unwrap_or("0");
        let h = |x: &str| u32::from_str_radix(x, 16).ok();
        Some([h(dom)?, h(bus)?, h(dev)?, h(func)?])
    };
    matches!((parse(a), parse(b)), (Some(x), Some(y)) if x == y)
}

/// UUIDs equal as 32 hex digits: case, dashes and NVML's `GPU-` prefix aside.
fn same_uuid(a: &str, b: &str) -> bool {
    let digits = |s: &str| -> Option<String> {
        let s = s.trim().trim_end_matches('\0');
        let s = s
            .strip_prefix("GPU-")
            .or_else(|| s.strip_prefix("gpu-"))
            .unwrap_or(s);
        let d: String = s.chars().filter(|c| *c != '-').collect();
        (d.len() == 32 && d.chars().all(|c| c.is_ascii_hexdigit())).then(|| d.to_lowercase())
    };
    matches!((digits(a), digits(b)), (Some(x), Some(y)) if x == y)
}

type Ret = c_int;
type Device = *mut c_void;
const NVML_SUCCESS: Ret = 0;
/// `NVML_DEVICE_MIG_ENABLE`.
const MIG_ENABLE: c_uint = 1;
/// `NVML_DEVICE_UUID_V2_BUFFER_SIZE`.
const UUID_BUFFER: usize = 96;

/// `nvmlPciInfo_t` (NVML 11 and later: `nvmlDeviceGetPciInfo_v3`).
#[repr(C)]
#[derive(Default)]
struct PciInfo {
    bus_id_legacy: [c_char; 16],
    domain: c_uint,
    bus: c_uint,
    device: c_uint,
    pci_device_id: c_uint,
    pci_subsystem_id: c_uint,
    bus_id: [c_char; 32],
}

impl PciInfo {
    /// `domain:bus:device.0` from the numeric fields (the function is always 0 for a GPU's
    /// NVML entry).
    fn bus_id(&self) -> String {
        format!("{:08x}:{:02x}:{:02x}.0", self.domain, self.bus, self.device)
    }
}

struct Api {
    shutdown: unsafe extern "C" fn() -> Ret,
    error_string: unsafe extern "C" fn(Ret) -> *const c_char,
    total_energy: unsafe extern "C" fn(Device, *mut c_ulonglong) -> Ret,
    power_usage: unsafe extern "C" fn(Device, *mut c_uint) -> Ret,
}

struct Gpu {
    handle: Device,
    name: String,
    bus: Option<String>,
    uuid: Option<String>,
    energy_counter: bool,
    /// MIG mode is enabled now: the board is shared by its GPU instances.
    mig: bool,
}

pub struct NvmlMeter {
    lib_name: String,
    // Field order: the API's pointers and the device handles are dropped before the library.
    api: Option<Api>,
    gpus: Vec<Gpu>,
    first_mj: Vec<u64>,
    _lib: Option<Library>,
    availability: Availability,
    /// The GPU to meter alone, if any.
    want: Option<GpuMatch>,
    /// How often the readings update, as probed.
    period: Option<Duration>,
}

// SAFETY: NVML is thread-safe, and its device handles are plain tokens usable from any
// thread; the meter is used by one thread at a time (moved into the sampler and back).
unsafe impl Send for NvmlMeter {}

impl NvmlMeter {
    /// Load `lib` (normally [`LIBRARY`]) and find the GPUs: the one `want` names alone, or
    /// every GPU.
    pub fn open(lib: &str, want: Option<&GpuMatch>) -> NvmlMeter {
        let mut m = NvmlMeter {
            lib_name: lib.to_string(),
            api: None,
            gpus: Vec::new(),
            first_mj: Vec::new(),
            _lib: None,
            availability: Availability::Available,
            want: want.cloned(),
            period: None,
        };
        if let Err(r) = m.setup().and_then(|()| m.keep_wanted()) {
            m.availability = Availability::Unavailable(r);
        }
        m
    }

    /// Keep only the wanted GPU (when one is wanted), or say which could not be matched.
    fn keep_wanted(&mut self) -> Result<(), String> {
        let Some(want) = &self.want else {
            return Ok(());
        };
        let k = self
            .gpus
            .iter()
            .position(|g| want.matches(&g.name, g.bus.as_deref(), g.uuid.as_deref()))
            .ok_or_else(|| {
                let listed: Vec<String> = (self.gpus.iter())
                    .map(|g| {
                        format!(
                            "{} at {} ({})",
                            g.name,
                            g.bus.as_deref().unwrap_or("?"),
                            g.uuid.as_deref().unwrap_or("no UUID")
                        )
                    })
                    .collect();
                format!(
                    "no NVML GPU matches the renderer (PCI bus id {}, UUID {}, name {}); NVML lists {}",
                    want.pci_bus_id.as_deref().unwrap_or("unknown"),
                    want.uuid.as_deref().unwrap_or("unknown"),
                    want.name.as_deref().unwrap_or("unknown"),
                    listed.join(", ")
                )
            })?;
        self.gpus = vec![self.gpus.swap_remove(k)];
        self.first_mj = vec![self.first_mj[k]];
        Ok(())
    }

    /// The GPUs found: name and whether they have the total energy counter.
    pub fn gpus(&self) -> Vec<(String, bool)> {
        self.gpus
            .iter()
            .map(|g| (g.name.clone(), g.energy_counter))
            .collect()
    }

    /// The GPUs metered that are in MIG mode.
    pub fn mig_gpus(&self) -> Vec<String> {
        (self.gpus.iter().filter(|g| g.mig))
            .map(|g| g.name.clone())
            .collect()
    }

    fn setup(&mut self) -> Result<(), String> {
        // SAFETY: loading NVML runs its initialisers, which have no preconditions.
        let lib = unsafe { Library::new(&self.lib_name) }
            .map_err(|e| format!("{} not found ({e})", self.lib_name))?;
        // SAFETY: each symbol is looked up with NVML's documented C signature.
        unsafe {
            macro_rules! sym {
                ($name:literal, $ty:ty) => {
                    *lib.get::<$ty>(concat!($name, "\0").as_bytes())
                        .map_err(|e| format!("{}: no {} ({e})", self.lib_name, $name))?
                };
            }
            let init = sym!("nvmlInit_v2", unsafe extern "C" fn() -> Ret);
            let count = sym!(
                "nvmlDeviceGetCount_v2",
                unsafe extern "C" fn(*mut c_uint) -> Ret
            );
            let by_index = sym!(
                "nvmlDeviceGetHandleByIndex_v2",
                unsafe extern "C" fn(c_uint, *mut Device) -> Ret
            );
            let get_name = sym!(
                "nvmlDeviceGetName",
                unsafe extern "C" fn(Device, *mut c_char, c_uint) -> Ret
            );
            let get_pci = lib
                .get::<unsafe extern "C" fn(Device, *mut PciInfo) -> Ret>(
                    b"nvmlDeviceGetPciInfo_v3\0",
                )
                .ok()
                .map(|f| *f);
            let get_uuid = lib
                .get::<unsafe extern "C" fn(Device, *mut c_char, c_uint) -> Ret>(
                    b"nvmlDeviceGetUUID\0",
                )
                .ok()
                .map(|f| *f);
            let get_mig = lib
                .get::<unsafe extern "C" fn(Device, *mut c_uint, *mut c_uint) -> Ret>(
                    b"nvmlDeviceGetMigMode\0",
                )
                .ok()
                .map(|f| *f);
            let api = Api {
                shutdown: sym!("nvmlShutdown", unsafe extern "C" fn() -> Ret),
                error_string: sym!(
                    "nvmlErrorString",
                    unsafe extern "C" fn(Ret) -> *const c_char
                ),
                total_energy: sym!(
                    "nvmlDeviceGetTotalEnergyConsumption",
                    unsafe extern "C" fn(Device, *mut c_ulonglong) -> Ret
                ),
                power_usage: sym!(
                    "nvmlDeviceGetPowerUsage",
                    unsafe extern "C" fn(Device, *mut c_uint) -> Ret
                ),
            };
            let err = |r: Ret| -> String {
                let p = (api.error_string)(r);
                if p.is_null() {
                    format!("NVML error {r}")
                } else {
                    CStr::from_ptr(p).to_string_lossy().into_owned()
                }
            };
            let r = init();
            if r != NVML_SUCCESS {
                return Err(format!("nvmlInit: {}", err(r)));
            }
            self._lib = Some(lib);
            let mut n: c_uint = 0;
            let r = count(&mut n);
            if r != NVML_SUCCESS {
                let e = err(r);
                self.api = Some(api);
                return Err(format!("nvmlDeviceGetCount: {e}"));
            }
            if n == 0 {
                self.api = Some(api);
                return Err("NVML lists no GPU".into());
            }
            for i in 0..n {
                let mut h: Device = std::ptr::null_mut();
                let r = by_index(i, &mut h);
                if r != NVML_SUCCESS {
                    let e = err(r);
                    self.api = Some(api);
                    return Err(format!("nvmlDeviceGetHandleByIndex({i}): {e}"));
                }
                let mut buf = [0 as c_char; 96];
                let name = if get_name(h, buf.as_mut_ptr(), buf.len() as c_uint) == NVML_SUCCESS {
                    CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned()
                } else {
                    format!("GPU {i}")
                };
                let mut mj: c_ulonglong = 0;
                let energy_counter = (api.total_energy)(h, &mut mj) == NVML_SUCCESS;
                if !energy_counter {
                    let mut mw: c_uint = 0;
                    let r = (api.power_usage)(h, &mut mw);
                    if r != NVML_SUCCESS {
                        let e = err(r);
                        self.api = Some(api);
                        return Err(format!(
                            "{name}: neither total energy nor power can be read ({e})"
                        ));
                    }
                }
                let bus = get_pci.and_then(|f| {
                    let mut info = PciInfo::default();
                    (f(h, &mut info) == NVML_SUCCESS).then(|| info.bus_id())
                });
                let uuid = get_uuid.and_then(|f| {
                    let mut buf = [0 as c_char; UUID_BUFFER];
                    (f(h, buf.as_mut_ptr(), buf.len() as c_uint) == NVML_SUCCESS)
                        .then(|| CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned())
                });
                // Not supported (a GPU without MIG, an older driver): not in MIG mode.
                let mig = get_mig.is_some_and(|f| {
                    let (mut current, mut pending): (c_uint, c_uint) = (0, 0);
                    f(h, &mut current, &mut pending) == NVML_SUCCESS && current == MIG_ENABLE
                });
                self.first_mj.push(mj);
                self.gpus.push(Gpu {
                    handle: h,
                    name,
                    bus,
                    uuid,
                    energy_counter,
                    mig,
                });
            }
            self.api = Some(api);
        }
        Ok(())
    }

    fn read(&mut self) -> Result<Sample, String> {
        let api = self.api.as_ref().ok_or("NVML is not loaded")?;
        let all_counters = self.gpus.iter().all(|g| g.energy_counter);
        let mut joules = 0.0;
        let mut watts = 0.0;
        for (k, g) in self.gpus.iter().enumerate() {
            // SAFETY: valid handles of an initialised NVML, out-pointers to locals.
            unsafe {
                if all_counters {
                    let mut mj: c_ulonglong = 0;
                    let r = (api.total_energy)(g.handle, &mut mj);
                    if r != NVML_SUCCESS {
                        return Err(format!("{}: total energy: NVML error {r}", g.name));
                    }
                    joules += mj.saturating_sub(self.first_mj[k]) as f64 * 1e-3;
                } else {
                    let mut mw: c_uint = 0;
                    let r = (api.power_usage)(g.handle, &mut mw);
                    if r != NVML_SUCCESS {
                        return Err(format!("{}: power: NVML error {r}", g.name));
                    }
                    watts += mw as f64 * 1e-3;
                }
            }
        }
        Ok(Sample::summed(all_counters, joules, watts))
    }
}

impl Meter for NvmlMeter {
    fn name(&self) -> &'static str {
        "nvml"
    }

    fn domain(&self) -> Domain {
        Domain::GpuBoard
    }

    fn update_period(&self) -> Option<Duration> {
        self.period
    }

    fn set_update_period(&mut self, period: Option<Duration>) {
        self.period = period;
    }

    fn shared(&self) -> Option<String> {
        let mig = self.mig_gpus();
        (!mig.is_empty()).then(|| {
            format!(
                "MIG mode is enabled on {}: the board's energy is shared by its GPU instances, whatever runs on them",
                mig.join(", ")
            )
        })
    }

    fn describe(&self) -> String {
        let how = |g: &Gpu| match (g.energy_counter, g.mig) {
            (true, false) => "total energy counter",
            (false, false) => "power readings, integrated",
            (true, true) => "total energy counter; MIG enabled: shared by its GPU instances",
            (false, true) => "power readings, integrated; MIG enabled: shared by its GPU instances",
        };
        described(
            format!("NVIDIA GPUs through NVML ({})", self.lib_name),
            if self.want.is_some() {
                "the rendering GPU alone: "
            } else {
                "sums "
            },
            (self.gpus.iter())
                .map(|g| format!("{} ({})", g.name, how(g)))
                .collect(),
        )
    }

    fn availability(&self) -> Availability {
        self.availability.clone()
    }

    fn sample(&mut self) -> Result<Sample, String> {
        self.availability.check()?;
        self.read()
    }

    fn caveats(&self) -> Vec<String> {
        let mut v: Vec<String> = vec![
            "NVML counts the GPU board only".into(),
            "NVML updates its energy and power every 20-100 ms: per-frame energy is taken from whole cells of at least ten updates, never from single frames".into(),
        ];
        v.extend(self.shared());
        v
    }

    fn set_unavailable(&mut self, reason: String) {
        self.availability = Availability::Unavailable(reason);
    }
}

impl Drop for NvmlMeter {
    fn drop(&mut self) {
        if let (Some(api), Some(_)) = (&self.api, &self._lib) {
            // SAFETY: NVML was initialised by this meter; shut it down once.
            unsafe { (api.shutdown)() };
        }
    }
}
