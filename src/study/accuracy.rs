//! `wattcast accuracy`: every configuration's frame against the float64 reference
//! ([`crate::base::reference`]).
//!
//! Metrics per configuration (unit x structure x build x intersection test):
//! - **hit/miss wrong**: share of pixels where the unit hits and the reference misses or the
//!   other way round;
//! - **prim wrong**: share of pixels where both hit but on different primitives, unless the
//!   two hits are a *tie*: `|t_unit - t_ref| <= 2 (B(p_ref) + B(p_unit))`, with `B` the
//!   forward error bound on float32 Möller–Trumbore's `t` ([`crate::base::reference::mt_t_error_bound`],
//!   a `gamma(n)` bound in the style of pbrt). Float32 cannot order two hits whose true
//!   distances differ by less than `B(p_ref) + B(p_unit)`, and the unit's reported `t` may
//!   itself be off by `B(p_unit)`; the factor 2 covers both. Ties are counted separately;
//! - **max/mean rel**: `|t_unit - t_ref| / t_ref` over the pixels where both hit;
//! - **unfinished**: rays a GPU frame left active (0 on the CPU).

use crate::accel::{self, bvh::Bvh, grid::Grid, kdtree::KdTree, BuildParams, Kind, Method};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::base::geom::MISS;
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use crate::base::reference::{self, mt_t_error_bound, Hit64, Ray64, Reference};
use crate::scene::Mesh;
use std::time::Instant;

/// How one answer compares with the reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Same primitive (or both miss).
    Agree,
    /// Different primitive, within the float error bound in `t`.
    Tie,
    /// Different primitive beyond the bound.
    WrongPrim,
    /// One hits, the other misses.
    WrongHitMiss,
}

/// Compare a unit's answer `got` (primitive, float32 `t`) for `ray` with the reference.
/// Returns the outcome and, when both hit, the relative distance error.
pub fn judge(
    mesh: &Mesh,
    ray: &Ray64,
    want: Option<Hit64>,
    got: Option<(u32, f32)>,
) -> (Outcome, Option<f64>) {
    match (want, got) {
        (None, None) => (Outcome::Agree, None),
        (Some(_), None) | (None, Some(_)) => (Outcome::WrongHitMiss, None),
        (Some(w), Some((p, t))) => {
            let t = t as f64;
            let rel = if w.t > 0.0 {
                (t - w.t).abs() / w.t
            } else {
                (t - w.t).abs()
            };
            if p == w.prim {
                return (Outcome::Agree, Some(rel));
            }
            let tri = |id: u32| mesh.tris.get(id as usize);
            let bound = match (tri(w.prim), tri(p)) {
                (Some(a), Some(b)) => 2.0 * (mt_t_error_bound(ray, a) + mt_t_error_bound(ray, b)),
                _ => 0.0,
            };
            if (t - w.t).abs() <= bound {
                (Outcome::Tie, Some(rel))
            } else {
                (Outcome::WrongPrim, Some(rel))
            }
        }
    }
}

/// Error metrics of one configuration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    pub rays: usize,
    pub wrong_hit_miss: usize,
    pub wrong_prim: usize,
    pub ties: usize,
    /// Pixels where both hit (the denominator of the mean relative error).
    pub both_hit: usize,
    pub max_rel: f64,
    pub sum_rel: f64,
    pub unfinished: u64,
}

impl Metrics {
    pub fn add(&mut self, o: Outcome, rel: Option<f64>) {
        self.rays += 1;
        match o {
            Outcome::Agree => {}
            Outcome::Tie => self.ties += 1,
            Outcome::WrongPrim => self.wrong_prim += 1,
            Outcome::WrongHitMiss => self.wrong_hit_miss += 1,
        }
        if let Some(r) = rel {
            self.both_hit += 1;
            self.sum_rel += r;
            if r > self.max_rel || r.is_nan() {
                self.max_rel = r;
            }
        }
    }
    pub fn mean_rel(&self) -> f64 {
        if self.both_hit == 0 {
            0.0
        } else {
            self.sum_rel / self.both_hit as f64
        }
    }
    /// Wrong answers of either kind (ties excluded).
    pub fn wrong(&self) -> usize {
        self.wrong_hit_miss + self.wrong_prim
    }
    fn pct(&self, n: usize) -> f64 {
        100.0 * n as f64 / self.rays.max(1) as f64
    }
}

/// Compare a frame with the reference frame (same camera, same size).
pub fn compare(mesh: &Mesh, cam: &RayGen, want: &Reference, frame: &Frame) -> Result<Metrics> {
    if frame.width != want.width || frame.height != want.height {
        return Err(Error::other(format!(
            "accuracy: frame {}x{} against reference {}x{}",
            frame.width, frame.height, want.width, want.height
        )));
    }
    let mut m = Metrics::default();
    let w = want.width;
    for k in 0..want.prim.len() {
        let ray = Ray64::from_ray(&cam.ray(k as u32 % w, k as u32 / w));
        let r = (want.prim[k] != MISS).then(|| Hit64 {
            t: want.t[k],
            prim: want.prim[k],
        });
        let g = (frame.prim[k] != MISS).then(|| (frame.prim[k], frame.depth[k]));
        let (o, rel) = judge(mesh, &ray, r, g);
        m.add(o, rel);
    }
    Ok(m)
}

/// `wattcast accuracy`.
#[derive(clap::Args, Debug, Clone)]
pub struct AccuracyArgs {
    /// A built-in scene or an .obj/.ply file.
    #[arg(long, default_value = "bunny")]
    pub scene: String,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    pub size: String,
    /// all, cpu or gpu.
    #[arg(long, default_value = "all")]
    pub unit: String,
    /// all, naive, grid, kd or bvh.
    #[arg(long, default_value = "all")]
    pub structure: String,
    /// all, faithful or sah.
    #[arg(long, default_value = "all")]
    pub build: String,
    /// all, mt or watertight.
    #[arg(long, default_value = "all")]
    pub intersect: String,
    /// Frame number: the default view turned this many degrees about the up axis.
    #[arg(long, default_value_t = 0)]
    pub frame: u32,
    /// Naive casters run only when triangles x pixels is at most this.
    #[arg(long, default_value_t = 4e9)]
    pub naive_limit: f64,
    /// CPU threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub unit: &'static str,
    pub structure: &'static str,
    pub build: &'static str,
    pub intersect: &'static str,
    pub metrics: Metrics,
    pub ms: f64,
}

fn pick<'a>(opt: &str, all: &[&'a str], what: &str) -> Result<Vec<&'a str>> {
    if opt == "all" {
        return Ok(all.to_vec());
    }
    all.iter()
        .find(|a| **a == opt)
        .map(|a| vec![*a])
        .ok_or_else(|| {
            Error::input(format!(
                "--{what}: unknown '{opt}' (all, {})",
                all.join(", ")
            ))
        })
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || Error::input(format!("--size: '{s}' is not WxH (e.g. 512x512)"));
    let (a, b) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = a.trim().parse().map_err(|_| bad())?;
    let h: u32 = b.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(bad());
    }
    Ok((w, h))
}

/// Run every selected configuration and return the table rows (printing skips and
/// failures as they happen).
pub fn run(args: &AccuracyArgs) -> Result<(Vec<Row>, String)> {
    let mesh = crate::scene::resolve(&args.scene)?;
    let (w, h) = parse_size(&args.size)?;
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(args.frame as f64)
        .raygen(w, h)?;
    let units = pick(&args.unit, &["cpu", "gpu"], "unit")?;
    let structs = pick(
        &args.structure,
        &["naive", "grid", "kd", "bvh"],
        "structure",
    )?;
    let builds = pick(&args.build, &["faithful", "sah"], "build")?;
    let tests = pick(&args.intersect, &["mt", "watertight"], "intersect")?;
    let pool = crate::cpu::pool(args.threads)?;
    let mut notes = String::new();
    let t0 = Instant::now();
    let want = pool.install(|| reference::render(mesh.tris.clone(), &mesh.active, &cam));
    notes.push_str(&format!(
        "reference: float64 BVH, {} of {} pixels hit, {:.0} ms\n",
        want.hits(),
        want.prim.len(),
        t0.elapsed().as_secs_f64() * 1e3
    ));
    let naive_cost = mesh.active.len() as f64 * (w as f64 * h as f64);
    let naive_ok = naive_cost <= args.naive_limit;
    let mut rows = Vec::new();
    let push = |rows: &mut Vec<Row>,
                unit,
                structure,
                build,
                intersect,
                frame: &Frame,
                ms,
                unf|
     -> Result<()> {
        let mut metrics = compare(&mesh, &cam, &want, frame)?;
        metrics.unfinished = unf;
        rows.push(Row {
            unit,
            structure,
            build,
            intersect,
            metrics,
            ms,
        });
        Ok(())
    };
    // Which builds apply to which structure.
    let applies = |s: &str, b: &str| b == "faithful" || s == "kd" || s == "bvh";
    let method = |b: &str| {
        if b == "sah" {
            Method::Sah
        } else {
            Method::Faithful
        }
    };
    let kind = |s: &str| Kind::parse(s).expect("known structure");
    let intersect = |t: &str| Intersect::parse(t).expect("known test");
    if units.contains(&"cpu") {
        for &t in &tests {
            for &s in &structs {
                for &b in builds.iter().filter(|b| applies(s, b)) {
                    if s == "naive" && !naive_ok {
                        notes.push_str(&format!(
                            "cpu naive {t}: skipped: {} triangles x {} pixels = {:.2e} tests exceeds --naive-limit {:.1e}\n",
                            mesh.active.len(), w * h, naive_cost, args.naive_limit
                        ));
                        continue;
                    }
                    let params = BuildParams {
                        method: method(b),
                        intersect: intersect(t),
                        ..Default::default()
                    };
                    let a = accel::build(kind(s), &mesh, &params);
                    let f = crate::cpu::render(a.as_ref(), &mesh.tris, &cam, &pool);
                    push(
                        &mut rows,
                        "cpu",
                        kind(s).name(),
                        method(b).name(),
                        intersect(t).name(),
                        &f.frame,
                        f.trace_ms,
                        0,
                    )?;
                }
            }
        }
    }
    if units.contains(&"gpu") {
        match crate::gpu::GpuSession::open() {
            Err(e) => notes.push_str(&format!("gpu: UNAVAILABLE: {e}: no gpu rows\n")),
            Ok(mut sess) => {
                notes.push_str(&format!("gpu: {}\n", sess.renderer()));
                for &t in &tests {
                    let opts = crate::gpu::GpuOptions {
                        intersect: intersect(t),
                        ..Default::default()
                    };
                    for &s in &structs {
                        for &b in builds.iter().filter(|b| applies(s, b)) {
                            if s == "naive" && !naive_ok {
                                notes.push_str(&format!(
                                    "gpu naive {t}: skipped: {naive_cost:.2e} tests exceeds --naive-limit {:.1e}\n",
                                    args.naive_limit
                                ));
                                continue;
                            }
                            let params = BuildParams {
                                method: method(b),
                                intersect: intersect(t),
                                ..Default::default()
                            };
                            let (g, k, v);
                            let target = match s {
                                "naive" => crate::gpu::GpuTarget::Naive,
                                "grid" => {
                                    g = Grid::build(&mesh, &params);
                                    crate::gpu::GpuTarget::Grid(&g)
                                }
                                "kd" => {
                                    k = KdTree::build_with(&mesh, &params);
                                    crate::gpu::GpuTarget::Kd(&k)
                                }
                                _ => {
                                    v = Bvh::build_with(&mesh, &params);
                                    crate::gpu::GpuTarget::Bvh(&v)
                                }
                            };
                            match sess.render(&mesh, target, &cam, &opts) {
                                Ok(f) => push(
                                    &mut rows,
                                    "gpu",
                                    kind(s).name(),
                                    method(b).name(),
                                    intersect(t).name(),
                                    &f.frame,
                                    f.wall_ms,
                                    f.unfinished,
                                )?,
                                Err(e) => {
                                    notes.push_str(&format!("gpu {s} {b} {t}: failed: {e}\n"))
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    Ok((rows, notes))
}

/// Format the table.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<4} {:<7} {:<9} {:<10} {:>9} {:>11} {:>9} {:>7} {:>10} {:>10} {:>10} {:>9}\n",
        "unit",
        "struct",
        "build",
        "intersect",
        "rays",
        "hit/miss %",
        "prim %",
        "ties",
        "max rel",
        "mean rel",
        "unfinished",
        "ms"
    );
    for r in rows {
        let m = &r.metrics;
        s.push_str(&format!(
            "{:<4} {:<7} {:<9} {:<10} {:>9} {:>11.4} {:>9.4} {:>7} {:>10.2e} {:>10.2e} {:>10} {:>9.1}\n",
            r.unit,
            r.structure,
            r.build,
            r.intersect,
            m.rays,
            m.pct(m.wrong_hit_miss),
            m.pct(m.wrong_prim),
            m.ties,
            m.max_rel,
            m.mean_rel(),
            m.unfinished,
            r.ms
        ));
    }
    s
}

/// `wattcast accuracy`: print the table for every selected configuration.
pub fn accuracy(args: &AccuracyArgs) -> Result<()> {
    let mesh_name = args.scene.clone();
    let (rows, notes) = run(args)?;
    println!("accuracy: scene {mesh_name}, {} (against the float64 reference; ties: different primitive within the float32 error bound on t)", args.size);
    print!("{notes}");
    print!("{}", table(&rows));
    Ok(())
}
