//! NVIDIA GPUs through NVML, loaded at run time (`libnvidia-ml.so.1`) so that machines
//! without the library build and run unaffected.
//!
//! Volta and newer GPUs keep a total energy counter (`nvmlDeviceGetTotalEnergyConsumption`,
//! millijoules since the driver loaded); older ones report only power
//! (`nvmlDeviceGetPowerUsage`, milliwatts), which the sampler integrates. Every GPU NVML
//! lists is summed. NVML refreshes these values every 20-100 ms, so a single frame's energy
//! is never taken from it: per-frame energy always comes from whole cells.

use super::{described, Availability, Meter, Sample};
use libloading::Library;
use std::ffi::{c_char, c_int, c_uint, c_ulonglong, c_void, CStr};

/// The library loaded.
pub const LIBRARY: &str = "libnvidia-ml.so.1";

type Ret = c_int;
type Device = *mut c_void;
const NVML_SUCCESS: Ret = 0;

struct Api {
    shutdown: unsafe extern "C" fn() -> Ret,
    error_string: unsafe extern "C" fn(Ret) -> *const c_char,
    total_energy: unsafe extern "C" fn(Device, *mut c_ulonglong) -> Ret,
    power_usage: unsafe extern "C" fn(Device, *mut c_uint) -> Ret,
}

struct Gpu {
    handle: Device,
    name: String,
    energy_counter: bool,
}

pub struct NvmlMeter {
    lib_name: String,
    // Field order: the API's pointers and the device handles are dropped before the library.
    api: Option<Api>,
    gpus: Vec<Gpu>,
    first_mj: Vec<u64>,
    _lib: Option<Library>,
    availability: Availability,
}

// SAFETY: NVML is thread-safe, and its device handles are plain tokens usable from any
// thread; the meter is used by one thread at a time (moved into the sampler and back).
unsafe impl Send for NvmlMeter {}

impl NvmlMeter {
    /// Load `lib` (normally [`LIBRARY`]) and find the GPUs.
    pub fn open(lib: &str) -> NvmlMeter {
        let mut m = NvmlMeter {
            lib_name: lib.to_string(),
            api: None,
            gpus: Vec::new(),
            first_mj: Vec::new(),
            _lib: None,
            availability: Availability::Available,
        };
        if let Err(r) = m.setup() {
            m.availability = Availability::Unavailable(r);
        }
        m
    }

    /// The GPUs found: name and whether they have the total energy counter.
    pub fn gpus(&self) -> Vec<(String, bool)> {
        self.gpus
            .iter()
            .map(|g| (g.name.clone(), g.energy_counter))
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
                self.first_mj.push(mj);
                self.gpus.push(Gpu {
                    handle: h,
                    name,
                    energy_counter,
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

    fn describe(&self) -> String {
        let how = |counter: bool| match counter {
            true => "total energy counter",
            false => "power readings, integrated",
        };
        described(
            format!("NVIDIA GPUs through NVML ({})", self.lib_name),
            "sums ",
            (self.gpus.iter())
                .map(|g| format!("{} ({})", g.name, how(g.energy_counter)))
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
        vec![
            "NVML counts the GPU board only".into(),
            "NVML updates its energy and power every 20-100 ms: per-frame energy is taken from whole cells, never from single frames".into(),
        ]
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
