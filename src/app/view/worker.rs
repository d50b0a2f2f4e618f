//! The render worker: two threads, one per unit, that share the scenes and their structures
//! (each built once per scene, on first use, and kept), so the window thread never waits on
//! a frame. The CPU thread owns the CPU pool; the GPU thread owns the GPU session (GL
//! contexts are per thread) and renders the GPU configurations and the raster baseline.
//! Requests go over a channel per thread, replies come back over one channel, and a wake-up
//! callback tells the event loop that a reply is there. While a frame renders the window
//! keeps showing the last one.
//!
//! A CPU frame can be interrupted: the window raises [`Worker::cancel`] when the user asks for
//! something else, and the rows not yet started are skipped. A GPU frame runs to its end (the
//! GPU unit offers no way to stop between passes), but while it does the CPU configurations
//! can be shown: the window leaves that frame behind and asks the CPU thread.

use super::state::{Config, Orbit};
use crate::accel::bvh::Bvh;
use crate::accel::grid::Grid;
use crate::accel::kdtree::KdTree;
use crate::accel::naive::Naive;
use crate::accel::{Accel, BuildParams, Counters, Kind};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::base::geom::Triangle;
use crate::base::output::Frame;
use crate::cpu::{self, CpuFrame};
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::{self, Mesh};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Instant;

/// One frame the window wants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Request {
    /// Increasing; a reply names the request it answers.
    pub id: u64,
    /// The viewer's frame number (frames finished before this one).
    pub frame_no: u64,
    /// Index into the worker's scene list.
    pub scene: usize,
    pub config: Config,
    pub width: u32,
    pub height: u32,
    pub orbit: Orbit,
}

impl Request {
    /// Whether `o` asks for the same kind of frame (same scene, configuration and size):
    /// frame rates are measured over a run of such frames.
    pub fn same_run(&self, o: &Request) -> bool {
        self.scene == o.scene
            && self.config == o.config
            && self.width == o.width
            && self.height == o.height
    }
}

/// A finished frame and what it cost.
#[derive(Clone, Debug)]
pub struct Finished {
    pub request: Request,
    pub scene: String,
    pub triangles: usize,
    /// The camera the frame was cast from.
    pub camera: Camera,
    pub frame: Frame,
    /// Tracing time: the CPU's trace time, or the GPU's wall time from the first pass to the
    /// end of the last (upload and read-back excluded), as `wattcast render` reports them.
    pub render_ms: f64,
    /// The worker's wall time for the whole frame (read-back and hand-over included).
    pub total_ms: f64,
    pub gpu_ms: Option<f64>,
    /// GPU: traversal passes and rays left unfinished.
    pub passes: Option<u32>,
    pub unfinished: Option<u64>,
    /// CPU: the work done.
    pub counters: Option<Counters>,
    pub threads: Option<usize>,
}

/// What the worker tells the window.
#[derive(Debug)]
pub enum Reply {
    /// Work before the frame can start: loading a scene, building a structure, opening the
    /// GPU unit.
    Busy {
        id: u64,
        what: String,
    },
    /// Loading and building are over: the frame itself is being cast.
    Started {
        id: u64,
    },
    /// A structure finished building (kept for the scene from now on).
    Built {
        scene: String,
        kind: Kind,
        ms: f64,
    },
    Done(Box<Finished>),
    /// The frame was interrupted by [`Worker::cancel`].
    Cancelled {
        id: u64,
    },
    Failed {
        id: u64,
        error: Error,
    },
}

/// A scene the viewer can switch to: its `--scene` spec, and the mesh once loaded.
pub struct SceneSlot {
    pub spec: String,
    pub mesh: Option<Mesh>,
}

/// One scene and its structures, each built on first use (by whichever unit's thread asks
/// first; the other waits for that build) and kept for the viewer's lifetime.
struct SceneData {
    mesh: Mesh,
    base: Camera,
    naive: OnceLock<Naive>,
    grid: OnceLock<Grid>,
    kd: OnceLock<KdTree>,
    bvh: OnceLock<Bvh>,
}

impl SceneData {
    fn new(mesh: Mesh) -> SceneData {
        SceneData {
            base: Camera::default_for(&mesh.bounds),
            mesh,
            naive: OnceLock::new(),
            grid: OnceLock::new(),
            kd: OnceLock::new(),
            bvh: OnceLock::new(),
        }
    }

    fn has(&self, k: Kind) -> bool {
        match k {
            Kind::Naive => self.naive.get().is_some(),
            Kind::Grid => self.grid.get().is_some(),
            Kind::Kd => self.kd.get().is_some(),
            Kind::Bvh => self.bvh.get().is_some(),
        }
    }

    /// Build `k` unless it is built (blocking while another thread builds it).
    fn build(&self, k: Kind, params: &BuildParams) {
        let m = &self.mesh;
        match k {
            Kind::Naive => drop(self.naive.get_or_init(|| Naive::build(m))),
            Kind::Grid => drop(self.grid.get_or_init(|| Grid::build(m, params))),
            Kind::Kd => drop(self.kd.get_or_init(|| KdTree::build(m, params))),
            Kind::Bvh => drop(self.bvh.get_or_init(|| Bvh::build(m))),
        }
    }

    fn accel(&self, k: Kind) -> &dyn Accel {
        match k {
            Kind::Naive => self.naive.get().expect("built") as &dyn Accel,
            Kind::Grid => self.grid.get().expect("built"),
            Kind::Kd => self.kd.get().expect("built"),
            Kind::Bvh => self.bvh.get().expect("built"),
        }
    }

    fn target(&self, c: Config) -> GpuTarget<'_> {
        match c {
            Config::Raster => GpuTarget::Raster,
            Config::Gpu(Kind::Naive) => GpuTarget::Naive,
            Config::Gpu(Kind::Grid) => GpuTarget::Grid(self.grid.get().expect("built")),
            Config::Gpu(Kind::Kd) => GpuTarget::Kd(self.kd.get().expect("built")),
            Config::Gpu(Kind::Bvh) => GpuTarget::Bvh(self.bvh.get().expect("built")),
            Config::Cpu(_) => unreachable!("a CPU configuration has no GPU target"),
        }
    }
}

/// The scenes both unit threads share.
struct Store {
    specs: Vec<String>,
    scenes: Vec<OnceLock<std::result::Result<Arc<SceneData>, String>>>,
    params: BuildParams,
}

struct Shared {
    /// Requests with an id at most this are to be abandoned.
    cancel_upto: AtomicU64,
    /// Rows of the CPU frame in flight done so far (for the progress display).
    rows_done: AtomicU64,
    /// Whether a CPU frame is in flight.
    cpu_busy: AtomicBool,
}

/// The window's handle on the worker: one thread for the CPU unit and one for the GPU unit
/// (which owns the GPU session), sharing the scenes and structures. A CPU frame can be
/// interrupted; a GPU frame cannot, but while one renders the CPU configurations stay
/// available.
pub struct Worker {
    cpu_tx: Option<Sender<Request>>,
    gpu_tx: Option<Sender<Request>>,
    rx: Receiver<Reply>,
    shared: Arc<Shared>,
    handles: Vec<JoinHandle<()>>,
}

type Wake = Arc<dyn Fn() + Send + Sync>;

impl Worker {
    /// Start the worker over `scenes` (the first one usually loaded already). `wake` is
    /// called after every reply is queued.
    /// `pipeline`: the GPU's pipeline and the fragment pipeline's tiles per side.
    pub fn spawn(
        scenes: Vec<SceneSlot>,
        threads: Option<usize>,
        (pipeline, tiles): (crate::gpu::GpuPipeline, u32),
        wake: Wake,
    ) -> Result<Worker> {
        let pool = cpu::pool(threads)?;
        let store = Arc::new(Store {
            specs: scenes.iter().map(|s| s.spec.clone()).collect(),
            scenes: scenes
                .into_iter()
                .map(|s| match s.mesh {
                    Some(m) => OnceLock::from(Ok(Arc::new(SceneData::new(m)))),
                    None => OnceLock::new(),
                })
                .collect(),
            params: BuildParams::default(),
        });
        let (reply_tx, rx) = channel::<Reply>();
        let shared = Arc::new(Shared {
            cancel_upto: AtomicU64::new(0),
            rows_done: AtomicU64::new(0),
            cpu_busy: AtomicBool::new(false),
        });
        let mut handles = vec![];
        let mut txs = vec![];
        for (name, pool) in [
            ("wattcast-view-cpu", Some(pool)),
            ("wattcast-view-gpu", None),
        ] {
            let (tx, req_rx) = channel::<Request>();
            let (store, shared, out, wake) = (
                store.clone(),
                shared.clone(),
                reply_tx.clone(),
                wake.clone(),
            );
            let h = std::thread::Builder::new()
                .name(name.into())
                .spawn(move || {
                    // Made here: the GPU session belongs to this thread.
                    let mut w = UnitThread {
                        store,
                        pool,
                        gpu: None,
                        opts: GpuOptions {
                            pipeline,
                            tiles,
                            ..GpuOptions::default()
                        },
                        shared,
                        out,
                        wake,
                    };
                    w.run(req_rx)
                })
                .map_err(|e| Error::other(format!("cannot start the render thread: {e}")))?;
            handles.push(h);
            txs.push(tx);
        }
        let gpu_tx = txs.pop();
        let cpu_tx = txs.pop();
        Ok(Worker {
            cpu_tx,
            gpu_tx,
            rx,
            shared,
            handles,
        })
    }

    /// Ask for a frame, on its unit's thread. Requests queued behind the frame in flight
    /// there are collapsed: only the newest is rendered.
    pub fn send(&self, r: Request) {
        let tx = if r.config.on_gpu() {
            &self.gpu_tx
        } else {
            &self.cpu_tx
        };
        if let Some(tx) = tx {
            let _ = tx.send(r);
        }
    }

    /// The next reply, if one is waiting.
    pub fn try_recv(&self) -> Option<Reply> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => None,
        }
    }

    /// Abandon request `id` (and any earlier one) where it can still be stopped: a CPU frame
    /// at its next row, any frame not yet started.
    pub fn cancel(&self, id: u64) {
        self.shared.cancel_upto.fetch_max(id, Ordering::SeqCst);
    }

    /// Rows of the CPU frame in flight done so far, if one is in flight.
    pub fn cpu_rows_done(&self) -> Option<u64> {
        self.shared
            .cpu_busy
            .load(Ordering::SeqCst)
            .then(|| self.shared.rows_done.load(Ordering::Relaxed))
    }

    /// Stop the worker: frames in flight are abandoned where they can be, and the threads
    /// are waited for up to `patience` (a GPU frame cannot be interrupted; after that its
    /// thread is left to end with the process).
    pub fn stop(mut self, patience: std::time::Duration) {
        self.cancel(u64::MAX);
        self.cpu_tx = None;
        self.gpu_tx = None;
        let t0 = Instant::now();
        for h in self.handles.drain(..) {
            while !h.is_finished() && t0.elapsed() < patience {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
    }
}

/// One unit's thread: the CPU pool, or the GPU session.
struct UnitThread {
    store: Arc<Store>,
    pool: Option<rayon::ThreadPool>,
    gpu: Option<std::result::Result<GpuSession, String>>,
    opts: GpuOptions,
    shared: Arc<Shared>,
    out: Sender<Reply>,
    wake: Wake,
}

impl UnitThread {
    fn send(&self, r: Reply) {
        let _ = self.out.send(r);
        (self.wake)();
    }

    fn run(&mut self, rx: Receiver<Request>) {
        while let Ok(mut req) = rx.recv() {
            // Only the newest request matters.
            while let Ok(r) = rx.try_recv() {
                req = r;
            }
            if self.cancelled(req.id) {
                self.send(Reply::Cancelled { id: req.id });
                continue;
            }
            let reply = match self.frame(&req) {
                Ok(Some(f)) => Reply::Done(Box::new(f)),
                Ok(None) => Reply::Cancelled { id: req.id },
                Err(error) => Reply::Failed { id: req.id, error },
            };
            self.send(reply);
        }
    }

    fn cancelled(&self, id: u64) -> bool {
        self.shared.cancel_upto.load(Ordering::SeqCst) >= id
    }

    /// The scene of `req` (loaded once) with the structure it needs (built once).
    fn prepare(&mut self, req: &Request) -> Result<Arc<SceneData>> {
        let store = self.store.clone();
        let (Some(spec), Some(cell)) = (store.specs.get(req.scene), store.scenes.get(req.scene))
        else {
            return Err(Error::other(format!("no scene number {}", req.scene)));
        };
        if cell.get().is_none() {
            self.send(Reply::Busy {
                id: req.id,
                what: format!("loading {spec}"),
            });
        }
        let sd = cell
            .get_or_init(|| {
                scene::resolve(spec)
                    .map(|m| Arc::new(SceneData::new(m)))
                    .map_err(|e| e.to_string())
            })
            .clone()
            .map_err(Error::input)?;
        if let Some(kind) = req.config.kind() {
            if !sd.has(kind) {
                self.send(Reply::Busy {
                    id: req.id,
                    what: format!("building {} for {}", kind.name(), sd.mesh.name),
                });
                let t0 = Instant::now();
                sd.build(kind, &store.params);
                self.send(Reply::Built {
                    scene: sd.mesh.name.clone(),
                    kind,
                    ms: t0.elapsed().as_secs_f64() * 1e3,
                });
            }
        }
        if req.config.on_gpu() && self.gpu.is_none() {
            self.send(Reply::Busy {
                id: req.id,
                what: "opening the GPU unit".into(),
            });
            self.gpu = Some(GpuSession::open().map_err(|e| e.to_string()));
        }
        Ok(sd)
    }

    fn frame(&mut self, req: &Request) -> Result<Option<Finished>> {
        let t0 = Instant::now();
        let sd = self.prepare(req)?;
        self.send(Reply::Started { id: req.id });
        let camera = req.orbit.camera(&sd.base);
        let cam = camera.raygen(req.width, req.height)?;
        let mut fin = Finished {
            request: *req,
            scene: sd.mesh.name.clone(),
            triangles: sd.mesh.tris.len(),
            camera,
            frame: Frame {
                width: 0,
                height: 0,
                prim: vec![],
                depth: vec![],
                cost: vec![],
                rgba: vec![],
            },
            render_ms: 0.0,
            total_ms: 0.0,
            gpu_ms: None,
            passes: None,
            unfinished: None,
            counters: None,
            threads: None,
        };
        match req.config {
            Config::Cpu(kind) => {
                let pool = self.pool.as_ref().expect("the CPU thread has the pool");
                self.shared.rows_done.store(0, Ordering::Relaxed);
                self.shared.cpu_busy.store(true, Ordering::SeqCst);
                let shared = &self.shared;
                let id = req.id;
                let stop = || shared.cancel_upto.load(Ordering::Relaxed) >= id;
                let f = render_cpu(
                    sd.accel(kind),
                    &sd.mesh.tris,
                    &cam,
                    pool,
                    &stop,
                    &shared.rows_done,
                );
                self.shared.cpu_busy.store(false, Ordering::SeqCst);
                let Some(f) = f else {
                    return Ok(None);
                };
                fin.frame = f.frame;
                fin.render_ms = f.trace_ms;
                fin.counters = Some(f.counters);
                fin.threads = Some(pool.current_num_threads());
            }
            Config::Gpu(_) | Config::Raster => {
                let gpu = match self.gpu.as_mut() {
                    Some(Ok(g)) => g,
                    Some(Err(e)) => {
                        return Err(Error::unavailable(format!("GPU unit unavailable: {e}")))
                    }
                    None => unreachable!("opened in prepare"),
                };
                let f = gpu.render(&sd.mesh, sd.target(req.config), &cam, &self.opts)?;
                fin.frame = f.frame;
                fin.render_ms = f.wall_ms;
                fin.gpu_ms = f.gpu_ms;
                fin.passes = Some(f.passes);
                fin.unfinished = Some(f.unfinished);
            }
        }
        fin.total_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(Some(fin))
    }
}

/// The CPU frame of the viewer: [`cpu::render_interruptible`] without skipping, so that
/// it is row for row the frame `wattcast render --faithful` casts.
pub fn render_cpu(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    stop: &(dyn Fn() -> bool + Sync),
    rows_done: &AtomicU64,
) -> Option<CpuFrame> {
    cpu::render_interruptible(
        accel,
        tris,
        cam,
        pool,
        &cpu::CpuOptions::faithful(),
        stop,
        Some(rows_done),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::builtin;
    use std::time::Duration;

    #[test]
    fn the_interruptible_cpu_path_is_the_cpu_unit_pixel_for_pixel() {
        let mesh = builtin::load("toys").unwrap().unwrap();
        let pool = cpu::pool(Some(2)).unwrap();
        let cam = Camera::default_for(&mesh.bounds)
            .rotated(33.0)
            .raygen(64, 48)
            .unwrap();
        let params = BuildParams::default();
        for kind in [Kind::Grid, Kind::Kd, Kind::Bvh] {
            let acc = crate::accel::build(kind, &mesh, &params);
            let want = cpu::render(acc.as_ref(), &mesh.tris, &cam, &pool);
            let rows = AtomicU64::new(0);
            let got = render_cpu(acc.as_ref(), &mesh.tris, &cam, &pool, &|| false, &rows).unwrap();
            assert_eq!(rows.load(Ordering::Relaxed), 48);
            assert_eq!(got.frame.prim, want.frame.prim, "{kind:?}");
            assert_eq!(got.frame.rgba, want.frame.rgba, "{kind:?}");
            assert_eq!(got.frame.cost, want.frame.cost, "{kind:?}");
            assert_eq!(
                got.frame
                    .depth
                    .iter()
                    .map(|d| d.to_bits())
                    .collect::<Vec<_>>(),
                want.frame
                    .depth
                    .iter()
                    .map(|d| d.to_bits())
                    .collect::<Vec<_>>()
            );
            assert_eq!(got.counters, want.counters);
        }
        let acc = crate::accel::build(Kind::Naive, &mesh, &params);
        let rows = AtomicU64::new(0);
        assert!(render_cpu(acc.as_ref(), &mesh.tris, &cam, &pool, &|| true, &rows).is_none());
        assert_eq!(rows.load(Ordering::Relaxed), 0);
    }

    fn recv(w: &Worker) -> Reply {
        let t0 = Instant::now();
        loop {
            if let Some(r) = w.try_recv() {
                return r;
            }
            assert!(t0.elapsed() < Duration::from_secs(60), "worker silent");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn done(w: &Worker) -> Box<Finished> {
        loop {
            match recv(w) {
                Reply::Done(f) => return f,
                Reply::Failed { error, .. } => panic!("{error}"),
                _ => {}
            }
        }
    }

    #[test]
    fn worker_builds_once_per_scene_and_keeps_the_structures() {
        let tri = builtin::load("triangle").unwrap().unwrap();
        let scenes = vec![
            SceneSlot {
                spec: "triangle".into(),
                mesh: Some(tri),
            },
            SceneSlot {
                spec: "toys".into(),
                mesh: None,
            },
        ];
        let w = Worker::spawn(scenes, Some(2), Default::default(), Arc::new(|| {})).unwrap();
        let mut req = Request {
            id: 1,
            frame_no: 0,
            scene: 0,
            config: Config::Cpu(Kind::Bvh),
            width: 32,
            height: 32,
            orbit: Orbit::default(),
        };
        w.send(req);
        let mut built = 0;
        let f = loop {
            match recv(&w) {
                Reply::Built { kind, .. } => {
                    assert_eq!(kind, Kind::Bvh);
                    built += 1
                }
                Reply::Done(f) => break f,
                Reply::Failed { error, .. } => panic!("{error}"),
                _ => {}
            }
        };
        assert_eq!(built, 1);
        assert_eq!(f.scene, "triangle");
        assert!(f.frame.hits() > 0);
        // Same scene and structure again (another view): no second build.
        req.id = 2;
        req.orbit.yaw = 10.0;
        w.send(req);
        let mut replies = vec![];
        loop {
            let r = recv(&w);
            let end = matches!(r, Reply::Done(_) | Reply::Failed { .. });
            replies.push(r);
            if end {
                break;
            }
        }
        assert!(
            !replies.iter().any(|r| matches!(r, Reply::Built { .. })),
            "{replies:?}"
        );
        // A second scene is loaded on first use, and the frame matches the CPU unit's.
        req.id = 3;
        req.scene = 1;
        req.orbit = Orbit::default();
        req.config = Config::Cpu(Kind::Kd);
        w.send(req);
        let f = done(&w);
        assert_eq!(f.scene, "toys");
        let mesh = builtin::load("toys").unwrap().unwrap();
        let acc = crate::accel::build(Kind::Kd, &mesh, &BuildParams::default());
        let cam = Camera::default_for(&mesh.bounds).raygen(32, 32).unwrap();
        let want = cpu::render(acc.as_ref(), &mesh.tris, &cam, &cpu::pool(Some(1)).unwrap());
        assert_eq!(f.frame.prim, want.frame.prim);
        // A cancelled request is answered as such.
        w.cancel(4);
        req.id = 4;
        w.send(req);
        loop {
            match recv(&w) {
                Reply::Cancelled { id } => {
                    assert_eq!(id, 4);
                    break;
                }
                Reply::Done(_) => panic!("cancelled request rendered"),
                _ => {}
            }
        }
        w.stop(Duration::from_secs(10));
    }
}
