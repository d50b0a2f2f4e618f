//! `report.md`: the machine, the meters, the cells, the figures, Table 7-1, and the thesis'
//! published findings (chapters 6 and 7) side by side with the measured numbers, each
//! marked *agrees*, *differs* or *not measured*.
//!
//! How a finding is judged:
//! - "X is the most efficient": the smallest value among the ray casters (OpenGL, which
//!   rasterises, is not a candidate) of the cells that rendered every ray.
//! - An approximate number ("~1.6 times", "roughly 10 times", "at 50%") agrees when the
//!   measured ratio is within a factor of 1.5 of it; a stated range ("2 to 6 times") or
//!   bound ("less than half") is checked as stated.
//! - Where energy was not measured the same comparisons are made on seconds per frame, and
//!   the measured column says "(time)".
//! - The GPU Kd-tree failures are judged on the traversal passes a frame needed: the thesis
//!   ran one pass of 256 x 10 loop iterations (`--iters-per-pass 2560`), so a frame that
//!   needs more than one pass (or, with `--no-resume`, leaves rays unfinished) is one the
//!   thesis could not have rendered.

use super::figures::{scene_title, FigureInfo};
use super::results::{Row, Run};
use super::table::{self, Measure, TableRow};
use super::{size_name, Config};
use crate::accel::Kind;
use crate::base::error::Result;
use std::fmt::Write as _;
use std::path::PathBuf;

/// A verdict on one finding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    Agrees,
    Differs,
    NotMeasured(String),
}

impl Verdict {
    pub fn text(&self) -> String {
        match self {
            Verdict::Agrees => "agrees".into(),
            Verdict::Differs => "**differs**".into(),
            Verdict::NotMeasured(w) => format!("not measured ({w})"),
        }
    }
}

/// One of the thesis' findings, and what this run measured.
#[derive(Clone, Debug)]
pub struct Finding {
    pub section: &'static str,
    pub thesis: String,
    pub measured: String,
    pub verdict: Verdict,
}

const CPU_GRID: Config = Config::Cpu(Kind::Grid);
const CPU_KD: Config = Config::Cpu(Kind::Kd);
const CPU_BVH: Config = Config::Cpu(Kind::Bvh);
const CPU_NAIVE: Config = Config::Cpu(Kind::Naive);
const GPU_GRID: Config = Config::Gpu(Kind::Grid);
const GPU_KD: Config = Config::Gpu(Kind::Kd);
const GPU_BVH: Config = Config::Gpu(Kind::Bvh);
const STRUCTS: [Config; 6] = [CPU_GRID, CPU_KD, CPU_BVH, GPU_GRID, GPU_KD, GPU_BVH];

/// Within a factor of 1.5 of `stated`.
pub fn near(x: f64, stated: f64) -> bool {
    x >= stated / 1.5 && x <= stated * 1.5
}

/// What the findings are computed from.
struct Ev<'a> {
    rows: &'a [Row],
    m: Measure,
    sizes: Vec<(u32, u32)>,
}

type Check = std::result::Result<(String, bool), String>;

impl<'a> Ev<'a> {
    fn tag(&self) -> &'static str {
        if self.m.is_energy() {
            ""
        } else {
            " (time)"
        }
    }
    fn has_scene(&self, s: &str) -> bool {
        self.rows.iter().any(|r| r.scene == s)
    }
    fn size(&self, n: u32) -> std::result::Result<(u32, u32), String> {
        if self.sizes.contains(&(n, n)) {
            Ok((n, n))
        } else {
            Err(format!("no {n}x{n} cells"))
        }
    }
    fn largest(&self) -> std::result::Result<(u32, u32), String> {
        self.sizes.last().copied().ok_or_else(|| "no cells".into())
    }
    fn at_least(&self, n: u32) -> Vec<(u32, u32)> {
        self.sizes
            .iter()
            .copied()
            .filter(|s| s.0 as u64 * s.1 as u64 >= n as u64 * n as u64)
            .collect()
    }
    fn row(&self, scene: &str, c: Config, sz: (u32, u32)) -> Option<&'a Row> {
        table::find(self.rows, scene, &c.name(), sz)
    }
    fn val(&self, scene: &str, c: Config, sz: (u32, u32)) -> std::result::Result<f64, String> {
        let r = self.row(scene, c, sz).ok_or_else(|| {
            format!(
                "no {} cell for {scene} at {}",
                c.name(),
                size_name(sz.0, sz.1)
            )
        })?;
        if !r.ok() {
            return Err(format!(
                "{} {} {}: {}",
                scene,
                c.name(),
                size_name(sz.0, sz.1),
                r.status
            ));
        }
        if !r.complete() {
            return Err(format!(
                "{} {} {}: rays unfinished",
                scene,
                c.name(),
                size_name(sz.0, sz.1)
            ));
        }
        self.m.value(r).ok_or_else(|| {
            format!(
                "{} {} {}: no {}",
                scene,
                c.name(),
                size_name(sz.0, sz.1),
                self.m.unit()
            )
        })
    }
    fn rel(&self, scene: &str, c: Config, sz: (u32, u32)) -> std::result::Result<f64, String> {
        Ok(self.val(scene, c, sz)? / self.val(scene, CPU_GRID, sz)?)
    }
    /// The most efficient ray caster for `scene` at `sz` among the complete cells.
    fn best(
        &self,
        scene: &str,
        sz: (u32, u32),
        among: &[Config],
    ) -> std::result::Result<(Config, f64), String> {
        among
            .iter()
            .filter_map(|&c| self.val(scene, c, sz).ok().map(|v| (c, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| format!("no complete cell for {scene} at {}", size_name(sz.0, sz.1)))
    }
    fn casters(&self) -> Vec<Config> {
        Config::ALL.into_iter().filter(|c| c.casts_rays()).collect()
    }
    fn cpu(&self) -> Vec<Config> {
        Config::ALL
            .into_iter()
            .filter(|c| matches!(c, Config::Cpu(_)))
            .collect()
    }
    fn gpu(&self) -> Vec<Config> {
        Config::ALL
            .into_iter()
            .filter(|c| matches!(c, Config::Gpu(_)))
            .collect()
    }
}

fn fmt_rel(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.1}")
    } else if x >= 0.1 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}

fn sz(s: (u32, u32)) -> String {
    size_name(s.0, s.1)
}

/// Compute every finding.
pub fn findings(run: &Run) -> Vec<Finding> {
    let rows = &run.rows;
    let m = table::measure_for(
        rows.iter().filter(|r| r.unit != "opengl"),
        run.settings.subtract_idle,
    );
    let ev = Ev {
        rows,
        m,
        sizes: table::sizes(rows),
    };
    let mut out = Vec::new();
    let mut add =
        |section: &'static str, thesis: &str, scene: Option<&str>, check: &dyn Fn(&Ev) -> Check| {
            let res = match scene {
                Some(s) if !ev.has_scene(s) => Err(format!("no {s} cells")),
                _ => check(&ev),
            };
            let (measured, verdict) = match res {
                Ok((text, ok)) => (
                    // Pass counts are no time or energy: no tag on them.
                    if text.starts_with("passes of") {
                        text
                    } else {
                        format!("{text}{}", ev.tag())
                    },
                    if ok {
                        Verdict::Agrees
                    } else {
                        Verdict::Differs
                    },
                ),
                Err(why) => ("—".to_string(), Verdict::NotMeasured(why)),
            };
            out.push(Finding {
                section,
                thesis: thesis.to_string(),
                measured,
                verdict,
            });
        };

    // Unit comparisons shared by several findings.
    let unit_best = |ev: &Ev,
                     scene: &str,
                     s: (u32, u32)|
     -> std::result::Result<(Config, f64, Config, f64), String> {
        let (c, cv) = ev.best(scene, s, &ev.cpu())?;
        let (g, gv) = ev.best(scene, s, &ev.gpu())?;
        Ok((c, cv, g, gv))
    };
    let list_best = |ev: &Ev,
                     scene: &str,
                     sizes: &[(u32, u32)]|
     -> std::result::Result<Vec<(String, Config)>, String> {
        let mut v = Vec::new();
        for &s in sizes {
            v.push((sz(s), ev.best(scene, s, &ev.casters())?.0));
        }
        if v.is_empty() {
            return Err("no such sizes".into());
        }
        Ok(v)
    };
    let show = |v: &[(String, Config)]| {
        v.iter()
            .map(|(s, c)| format!("{s}: {}", c.name()))
            .collect::<Vec<_>>()
            .join(", ")
    };

    // 6.1.1 The Single Triangle.
    let tri = "triangle";
    add(
        "6.1.1",
        "Single Triangle: at 128x128 the CPU takes less energy per frame than the GPU",
        Some(tri),
        &|ev| {
            let s = ev.size(128)?;
            let (c, cv, g, gv) = unit_best(ev, tri, s)?;
            Ok((
                format!(
                    "best CPU {} {:.3e}, best GPU {} {:.3e} {}",
                    c.name(),
                    cv,
                    g.name(),
                    gv,
                    ev.m.unit()
                ),
                cv < gv,
            ))
        },
    );
    add(
        "6.1.1",
        "Single Triangle: from 256x256 up the GPU is the more efficient unit",
        Some(tri),
        &|ev| {
            let sizes = ev.at_least(256);
            if sizes.is_empty() {
                return Err("no size of 256x256 or more".into());
            }
            let mut ok = true;
            let mut t = Vec::new();
            for s in sizes {
                let (_, cv, _, gv) = unit_best(ev, tri, s)?;
                ok &= gv < cv;
                t.push(format!("{}: GPU/CPU {}", sz(s), fmt_rel(gv / cv)));
            }
            Ok((t.join(", "), ok))
        },
    );
    add("6.1.1", "Single Triangle: at 1024x1024 the CPU structures take roughly 10 times the energy of their GPU counterparts", Some(tri), &|ev| {
        let s = ev.size(1024)?;
        let mut r = Vec::new();
        for k in [Kind::Grid, Kind::Kd, Kind::Bvh] {
            let x = ev.val(tri, Config::Cpu(k), s)? / ev.val(tri, Config::Gpu(k), s)?;
            r.push((k.name(), x));
        }
        let gm = (r.iter().map(|x| x.1.ln()).sum::<f64>() / r.len() as f64).exp();
        Ok((
            format!("CPU/GPU: {} (geometric mean {})", r.iter().map(|(k, x)| format!("{k} {}", fmt_rel(*x))).collect::<Vec<_>>().join(", "), fmt_rel(gm)),
            near(gm, 10.0),
        ))
    });
    add("6.1.1", "Single Triangle, CPU: the BasicAS and the BVH are the most efficient structures and the Kd-tree less so (no box test before the one triangle)", Some(tri), &|ev| {
        let mut mean = Vec::new();
        for c in [CPU_NAIVE, CPU_BVH, CPU_KD, CPU_GRID] {
            let v: Vec<f64> = ev.sizes.iter().filter_map(|&s| ev.rel(tri, c, s).ok()).collect();
            if v.is_empty() {
                return Err(format!("no {} cells", c.name()));
            }
            mean.push((c, v.iter().sum::<f64>() / v.len() as f64));
        }
        let g = |c: Config| mean.iter().find(|m| m.0 == c).map(|m| m.1).unwrap_or(f64::NAN);
        let ok = g(CPU_NAIVE).max(g(CPU_BVH)) < g(CPU_KD).min(g(CPU_GRID));
        Ok((
            format!("mean relative to the CPU grid: {}", mean.iter().map(|(c, v)| format!("{} {}", c.name(), fmt_rel(*v))).collect::<Vec<_>>().join(", ")),
            ok,
        ))
    });
    add("6.1.1", "Single Triangle, CPU: the BasicAS and the BVH reach 60% of the CPU grid's energy at best, the Kd-tree 90%", Some(tri), &|ev| {
        let best = |c: Config| -> std::result::Result<f64, String> {
            ev.sizes
                .iter()
                .filter_map(|&s| ev.rel(tri, c, s).ok())
                .reduce(f64::min)
                .ok_or_else(|| format!("no {} cells", c.name()))
        };
        let (n, b, k) = (best(CPU_NAIVE)?, best(CPU_BVH)?, best(CPU_KD)?);
        Ok((
            format!("best relative: naive {}, bvh {}, kd {}", fmt_rel(n), fmt_rel(b), fmt_rel(k)),
            near(n, 0.6) && near(b, 0.6) && near(k, 0.9),
        ))
    });
    add("6.1.1", "Single Triangle: at 128x128 the GPU ray casters take about 1.6 times the CPU grid's energy", Some(tri), &|ev| {
        let s = ev.size(128)?;
        let v: Vec<f64> = [GPU_GRID, GPU_KD, GPU_BVH].iter().filter_map(|&c| ev.rel(tri, c, s).ok()).collect();
        if v.is_empty() {
            return Err("no GPU cells at 128x128".into());
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        Ok((format!("GPU structures relative to the CPU grid: mean {}", fmt_rel(mean)), near(mean, 1.6)))
    });
    add(
        "6.1.1",
        "Single Triangle: at 1024x1024 the GPU is more than 10 times as efficient as the CPU grid",
        Some(tri),
        &|ev| {
            let s = ev.size(1024)?;
            let v: Vec<(Config, f64)> = [GPU_GRID, GPU_KD, GPU_BVH]
                .iter()
                .filter_map(|&c| ev.rel(tri, c, s).ok().map(|x| (c, x)))
                .collect();
            if v.is_empty() {
                return Err("no GPU cells at 1024x1024".into());
            }
            Ok((
                v.iter()
                    .map(|(c, x)| format!("{} {}", c.name(), fmt_rel(*x)))
                    .collect::<Vec<_>>()
                    .join(", ")
                    + " of the CPU grid",
                v.iter().all(|x| x.1 < 0.1),
            ))
        },
    );
    add(
        "6.1.1",
        "Single Triangle: OpenGL draws less power (~28 W) than the ray casters (36-47 W)",
        Some(tri),
        &|ev| {
            if !ev.m.is_energy() {
                return Err("power needs an energy meter".into());
            }
            let mut ok = true;
            let mut t = Vec::new();
            for &s in &ev.sizes {
                let Some(o) = ev.row(tri, Config::Raster, s).and_then(|r| r.watts) else {
                    continue;
                };
                let min = ev
                    .casters()
                    .iter()
                    .filter_map(|&c| {
                        ev.row(tri, c, s)
                            .filter(|r| r.complete())
                            .and_then(|r| r.watts)
                    })
                    .reduce(f64::min);
                if let Some(mn) = min {
                    ok &= o < mn;
                    t.push(format!(
                        "{}: OpenGL {o:.1} W, ray casters from {mn:.1} W",
                        sz(s)
                    ));
                }
            }
            if t.is_empty() {
                return Err("no OpenGL power".into());
            }
            Ok((t.join("; "), ok))
        },
    );

    // 6.1.2 The Toy Scene.
    let toys = "toys";
    add(
        "6.1.2",
        "Toy Scene: the BasicAS would not finish the scene within the five-minute test",
        Some(toys),
        &|ev| {
            let rs: Vec<&Row> = ev
                .rows
                .iter()
                .filter(|r| r.scene == toys && r.structure == "naive")
                .collect();
            if rs.is_empty() {
                return Err("no naive cells".into());
            }
            let ran: Vec<&&Row> = rs.iter().filter(|r| r.ok()).collect();
            if ran.is_empty() {
                return Err("skipped by --naive-budget, not run".into());
            }
            let worst = ran.iter().filter_map(|r| r.s_per_frame).fold(0.0, f64::max);
            Ok((
                format!("naive ran, slowest frame {worst:.2} s"),
                worst > 300.0,
            ))
        },
    );
    add(
        "6.1.2",
        "Toy Scene: the GPU Kd-tree takes 2 to 6 times the CPU grid's energy at every resolution",
        Some(toys),
        &|ev| {
            let mut t = Vec::new();
            let mut ok = true;
            for &s in &ev.sizes {
                let r = ev.rel(toys, GPU_KD, s)?;
                ok &= (2.0..=6.0).contains(&r);
                t.push(format!("{}: {}", sz(s), fmt_rel(r)));
            }
            Ok((t.join(", "), ok))
        },
    );
    add(
        "6.1.2",
        "Toy Scene: the other GPU structures take ~1.6 times the CPU grid's energy at 128x128",
        Some(toys),
        &|ev| {
            let s = ev.size(128)?;
            let (g, b) = (ev.rel(toys, GPU_GRID, s)?, ev.rel(toys, GPU_BVH, s)?);
            Ok((
                format!("gpu-grid {}, gpu-bvh {}", fmt_rel(g), fmt_rel(b)),
                near(g, 1.6) && near(b, 1.6),
            ))
        },
    );
    add(
        "6.1.2",
        "Toy Scene: ...and are ~10 times more efficient than it at high resolutions (1024x1024)",
        Some(toys),
        &|ev| {
            let s = ev.size(1024)?;
            let (g, b) = (ev.rel(toys, GPU_GRID, s)?, ev.rel(toys, GPU_BVH, s)?);
            Ok((
                format!("gpu-grid {}, gpu-bvh {}", fmt_rel(g), fmt_rel(b)),
                near(g, 0.1) && near(b, 0.1),
            ))
        },
    );
    add(
        "6.1.2",
        "Toy Scene: where the CPU is the more efficient unit, the Kd-tree is its best structure",
        Some(toys),
        &|ev| {
            let mut t = Vec::new();
            let mut ok = true;
            for &s in &ev.sizes {
                let (c, cv, _, gv) = unit_best(ev, toys, s)?;
                if cv < gv {
                    ok &= c == CPU_KD;
                    t.push(format!("{}: {}", sz(s), c.name()));
                }
            }
            if t.is_empty() {
                return Err("the CPU was the more efficient unit at no size".into());
            }
            Ok((format!("CPU wins at {}", t.join(", ")), ok))
        },
    );
    add("6.1.2", "Toy Scene: at high resolutions the GPU wins, the GPU grid slightly better than the GPU BVH", Some(toys), &|ev| {
        let s = ev.largest()?;
        let (best, _) = ev.best(toys, s, &ev.casters())?;
        let (g, b) = (ev.val(toys, GPU_GRID, s)?, ev.val(toys, GPU_BVH, s)?);
        Ok((
            format!("{}: best {}, gpu-grid/gpu-bvh {}", sz(s), best.name(), fmt_rel(g / b)),
            matches!(best, Config::Gpu(_)) && g < b,
        ))
    });

    // 6.1.3 The Small Dragon.
    let dragon = "dragon";
    add("6.1.3", "Small Dragon: the CPU BVH and CPU Kd-tree take less than half the CPU grid's energy per frame", Some(dragon), &|ev| {
        let mut t = Vec::new();
        let mut ok = true;
        for &s in &ev.sizes {
            let (b, k) = (ev.rel(dragon, CPU_BVH, s)?, ev.rel(dragon, CPU_KD, s)?);
            ok &= b < 0.5 && k < 0.5;
            t.push(format!("{}: bvh {} kd {}", sz(s), fmt_rel(b), fmt_rel(k)));
        }
        Ok((t.join(", "), ok))
    });
    add("6.1.3", "Small Dragon: at small resolutions (128x128) the GPU structures take 1.1 to 3.25 times the CPU grid's energy", Some(dragon), &|ev| {
        let s = ev.size(128)?;
        let v: Vec<(Config, f64)> = [GPU_GRID, GPU_KD, GPU_BVH].iter().map(|&c| ev.rel(dragon, c, s).map(|x| (c, x))).collect::<std::result::Result<_, _>>()?;
        Ok((
            v.iter().map(|(c, x)| format!("{} {}", c.name(), fmt_rel(*x))).collect::<Vec<_>>().join(", "),
            v.iter().all(|x| (1.1..=3.25).contains(&x.1)),
        ))
    });
    add(
        "6.1.3",
        "Small Dragon: every GPU structure beats the CPU grid at 768x768 and above",
        Some(dragon),
        &|ev| {
            let sizes = ev.at_least(768);
            if sizes.is_empty() {
                return Err("no size of 768x768 or more".into());
            }
            let mut t = Vec::new();
            let mut ok = true;
            for s in sizes {
                for c in [GPU_GRID, GPU_KD, GPU_BVH] {
                    let r = ev.rel(dragon, c, s)?;
                    ok &= r < 1.0;
                    t.push(format!("{} {} {}", sz(s), c.name(), fmt_rel(r)));
                }
            }
            Ok((t.join(", "), ok))
        },
    );
    add(
        "6.1.3",
        "Small Dragon: the GPU BVH is the best GPU structure, under 1/10 of the CPU grid's energy",
        Some(dragon),
        &|ev| {
            let s = ev.largest()?;
            let (g, _) = ev.best(dragon, s, &[GPU_GRID, GPU_KD, GPU_BVH])?;
            let r = ev.rel(dragon, GPU_BVH, s)?;
            Ok((
                format!(
                    "{}: best GPU {}, gpu-bvh {} of the CPU grid",
                    sz(s),
                    g.name(),
                    fmt_rel(r)
                ),
                g == GPU_BVH && r < 0.1,
            ))
        },
    );
    add("6.1.3", "Small Dragon: most efficient are the CPU BVH and Kd-tree below 256x256, the GPU BVH at larger sizes", Some(dragon), &|ev| {
        let s = ev.size(128)?;
        let (b, _) = ev.best(dragon, s, &ev.casters())?;
        let larger: Vec<(u32, u32)> = ev.at_least(512);
        let v = list_best(ev, dragon, &larger)?;
        let ok = matches!(b, c if c == CPU_BVH || c == CPU_KD) && v.iter().all(|x| x.1 == GPU_BVH);
        Ok((format!("128x128: {}, {}", b.name(), show(&v)), ok))
    });

    // 6.1.4 The Stanford Bunny.
    let bunny = "bunny";
    let passes = |ev: &Ev, scene: &str, s: (u32, u32)| -> std::result::Result<(u32, u64), String> {
        let r = ev
            .row(scene, GPU_KD, s)
            .ok_or_else(|| format!("no gpu-kd cell at {}", sz(s)))?;
        if !r.ok() {
            return Err(format!("gpu-kd {}: {}", sz(s), r.status));
        }
        Ok((r.passes_max.unwrap_or(0), r.unfinished.unwrap_or(0)))
    };
    let fails = |p: (u32, u64)| p.0 > 1 || p.1 > 0;
    let pshow = |s: (u32, u32), p: (u32, u64)| {
        if p.1 > 0 {
            format!("{}: {} rays unfinished", sz(s), p.1)
        } else {
            format!("{}: {} pass(es)", sz(s), p.0)
        }
    };
    add("6.1.4", "Stanford Bunny: the GPU Kd-tree could not render the bunny above 256x256 within the GPU's loop limit (one pass), and could at 256x256 and below", Some(bunny), &|ev| {
        let mut t = Vec::new();
        let mut ok = true;
        for &s in &ev.sizes {
            let p = passes(ev, bunny, s)?;
            let big = s.0 as u64 * s.1 as u64 > 256 * 256;
            ok &= fails(p) == big;
            t.push(pshow(s, p));
        }
        Ok((format!("passes of 2560 iterations needed: {}", t.join(", ")), ok))
    });
    add(
        "6.1.4",
        "Stanford Bunny: at 128x128 every CPU structure beats every GPU structure",
        Some(bunny),
        &|ev| {
            let s = ev.size(128)?;
            let worst_cpu = [CPU_GRID, CPU_KD, CPU_BVH]
                .iter()
                .map(|&c| ev.val(bunny, c, s))
                .collect::<std::result::Result<Vec<_>, _>>()?
                .into_iter()
                .fold(0.0, f64::max);
            let best_gpu = [GPU_GRID, GPU_KD, GPU_BVH]
                .iter()
                .filter_map(|&c| ev.val(bunny, c, s).ok())
                .fold(f64::INFINITY, f64::min);
            Ok((
                format!(
                    "worst CPU {worst_cpu:.3e}, best GPU {best_gpu:.3e} {}",
                    ev.m.unit()
                ),
                worst_cpu < best_gpu,
            ))
        },
    );
    add("6.1.4", "Stanford Bunny: at 128x128 the best is a CPU structure, the CPU BVH at 50% of the CPU grid (the thesis also names the CPU Kd-tree the most efficient there)", Some(bunny), &|ev| {
        let s = ev.size(128)?;
        let (b, _) = ev.best(bunny, s, &ev.casters())?;
        let r = ev.rel(bunny, CPU_BVH, s)?;
        Ok((format!("best {}, cpu-bvh {} of the CPU grid", b.name(), fmt_rel(r)), (b == CPU_BVH || b == CPU_KD) && near(r, 0.5)))
    });
    add(
        "6.1.4",
        "Stanford Bunny: at 128x128 the GPU grid is the least efficient structure",
        Some(bunny),
        &|ev| {
            let s = ev.size(128)?;
            let worst = STRUCTS
                .iter()
                .filter_map(|&c| ev.val(bunny, c, s).ok().map(|v| (c, v)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .ok_or("no cells")?;
            Ok((
                format!("least efficient {}", worst.0.name()),
                worst.0 == GPU_GRID,
            ))
        },
    );
    add(
        "6.1.4",
        "Stanford Bunny: at 256x256 and above the GPU BVH is the most efficient",
        Some(bunny),
        &|ev| {
            let v = list_best(ev, bunny, &ev.at_least(256))?;
            Ok((show(&v), v.iter().all(|x| x.1 == GPU_BVH)))
        },
    );
    add(
        "6.1.4",
        "Stanford Bunny: the GPU BVH takes 11% of the CPU grid's energy at 1024x1024",
        Some(bunny),
        &|ev| {
            let r = ev.rel(bunny, GPU_BVH, ev.size(1024)?)?;
            Ok((format!("{} of the CPU grid", fmt_rel(r)), near(r, 0.11)))
        },
    );

    // 6.1.5 The Complex Scene.
    let complex = "complex";
    add(
        "6.1.5",
        "Complex Scene: the GPU Kd-tree could not fully traverse the scene at any resolution",
        Some(complex),
        &|ev| {
            let mut t = Vec::new();
            let mut ok = true;
            for &s in &ev.sizes {
                let p = passes(ev, complex, s)?;
                ok &= fails(p);
                t.push(pshow(s, p));
            }
            Ok((
                format!("passes of 2560 iterations needed: {}", t.join(", ")),
                ok,
            ))
        },
    );
    add(
        "6.1.5",
        "Complex Scene: the GPU BVH is the most efficient at 256x256 and above",
        Some(complex),
        &|ev| {
            let v = list_best(ev, complex, &ev.at_least(256))?;
            Ok((show(&v), v.iter().all(|x| x.1 == GPU_BVH)))
        },
    );
    add(
        "6.1.5",
        "Complex Scene: the CPU Kd-tree is the most efficient at 128x128, at 42% of the CPU grid",
        Some(complex),
        &|ev| {
            let s = ev.size(128)?;
            let (b, _) = ev.best(complex, s, &ev.casters())?;
            let r = ev.rel(complex, CPU_KD, s)?;
            Ok((
                format!("best {}, cpu-kd {} of the CPU grid", b.name(), fmt_rel(r)),
                b == CPU_KD && near(r, 0.42),
            ))
        },
    );
    add("6.1.5", "Complex Scene: at 256x256 and above every structure (the GPU Kd-tree had no results) takes less than half the CPU grid's energy", Some(complex), &|ev| {
        let sizes = ev.at_least(256);
        if sizes.is_empty() {
            return Err("no size of 256x256 or more".into());
        }
        let mut worst: Option<(Config, (u32, u32), f64)> = None;
        for s in sizes {
            for c in [CPU_KD, CPU_BVH, GPU_GRID, GPU_BVH] {
                let r = ev.rel(complex, c, s)?;
                if worst.is_none_or(|w| r > w.2) {
                    worst = Some((c, s, r));
                }
            }
        }
        let w = worst.expect("sizes checked");
        Ok((format!("largest ratio {} ({} at {})", fmt_rel(w.2), w.0.name(), sz(w.1)), w.2 < 0.5))
    });
    add("6.1.5", "Complex Scene: the GPU BVH takes 20% of the CPU grid's energy at 256x256 and 6% at 1024x1024", Some(complex), &|ev| {
        let (a, b) = (ev.rel(complex, GPU_BVH, ev.size(256)?)?, ev.rel(complex, GPU_BVH, ev.size(1024)?)?);
        Ok((format!("256x256: {}, 1024x1024: {}", fmt_rel(a), fmt_rel(b)), near(a, 0.2) && near(b, 0.06)))
    });

    // 6.2: the structure choice at each of the thesis' sizes.
    for (n, want, sec) in [
        (128, CPU_KD, "6.2.1"),
        (256, GPU_BVH, "6.2.1"),
        (512, GPU_BVH, "6.2.2"),
        (1024, GPU_BVH, "6.2.3"),
    ] {
        let thesis = format!(
            "At {n}x{n} the {} is the most energy-efficient structure (its worst result over the scenes is the best)",
            want.label()
        );
        add(sec, &thesis, None, &|ev| {
            let s = ev.size(n)?;
            let ch = table::choose(
                ev.rows,
                s,
                &|_| true,
                matches!(ev.m, Measure::Energy { net: true }),
            );
            let best = ch
                .best()
                .ok_or("no configuration has complete results on every scene")?;
            let c = Config::parse(&best.config).map_err(|e| e.to_string())?;
            Ok((
                format!(
                    "chosen: {} (worst {:.3e} {} on {})",
                    c.name(),
                    best.worst,
                    ch.measure,
                    best.worst_scene
                ),
                c == want,
            ))
        });
    }
    add(
        "6.2.1",
        "At 256x256 the GPU BVH's cost is almost constant across the scenes, unlike the GPU grid's",
        None,
        &|ev| {
            let s = ev.size(256)?;
            let spread = |c: Config| -> std::result::Result<f64, String> {
                let v: Vec<f64> = table::scenes(ev.rows)
                    .iter()
                    .filter(|x| x.1 > 1)
                    .map(|x| ev.val(&x.0, c, s))
                    .collect::<std::result::Result<_, _>>()?;
                if v.len() < 2 {
                    return Err("fewer than two scenes".into());
                }
                Ok(v.iter().copied().fold(0.0, f64::max)
                    / v.iter().copied().fold(f64::INFINITY, f64::min))
            };
            let (b, g) = (spread(GPU_BVH)?, spread(GPU_GRID)?);
            Ok((
                format!(
                    "largest/smallest over the scenes: gpu-bvh {}, gpu-grid {}",
                    fmt_rel(b),
                    fmt_rel(g)
                ),
                b < g,
            ))
        },
    );

    // The abstract and section 6.1.
    add("abstract", "The choice of processing unit has the greatest effect on the cost per frame, then the viewport size, and the structure the least", None, &|ev| {
        let scenes = table::scenes(ev.rows);
        let (mut unit, mut size, mut structure) = (Vec::new(), Vec::new(), Vec::new());
        for (scene, _) in &scenes {
            for k in [Kind::Grid, Kind::Kd, Kind::Bvh] {
                for &s in &ev.sizes {
                    if let (Ok(c), Ok(g)) = (ev.val(scene, Config::Cpu(k), s), ev.val(scene, Config::Gpu(k), s)) {
                        unit.push((c / g).ln().abs());
                    }
                }
                for c in [Config::Cpu(k), Config::Gpu(k)] {
                    let v: Vec<f64> = ev.sizes.iter().filter_map(|&s| ev.val(scene, c, s).ok()).collect();
                    if v.len() >= 2 {
                        size.push((v.iter().copied().fold(0.0, f64::max) / v.iter().copied().fold(f64::INFINITY, f64::min)).ln());
                    }
                }
            }
            for &s in &ev.sizes {
                for unit_cfgs in [[CPU_GRID, CPU_KD, CPU_BVH], [GPU_GRID, GPU_KD, GPU_BVH]] {
                    let v: Vec<f64> = unit_cfgs.iter().filter_map(|&c| ev.val(scene, c, s).ok()).collect();
                    if v.len() >= 2 {
                        structure.push((v.iter().copied().fold(0.0, f64::max) / v.iter().copied().fold(f64::INFINITY, f64::min)).ln());
                    }
                }
            }
        }
        if unit.is_empty() || size.is_empty() || structure.is_empty() {
            return Err("needs CPU and GPU cells at two sizes or more".into());
        }
        let mean = |v: &[f64]| (v.iter().sum::<f64>() / v.len() as f64).exp();
        let (u, z, st) = (mean(&unit), mean(&size), mean(&structure));
        Ok((
            format!("typical factor between units {}, between the smallest and largest size {}, between structures of a unit {}", fmt_rel(u), fmt_rel(z), fmt_rel(st)),
            u > z && z > st,
        ))
    });

    // Chapter 7.
    add(
        "7",
        "At small resolutions (~128x128) the CPU is the most efficient processing unit",
        None,
        &|ev| {
            let s = ev.size(128)?;
            let mut t = Vec::new();
            let mut ok = true;
            for (scene, _) in table::scenes(ev.rows) {
                let (c, cv, g, gv) = unit_best(ev, &scene, s)?;
                ok &= cv < gv;
                t.push(format!(
                    "{scene}: {}",
                    if cv < gv { c.name() } else { g.name() }
                ));
            }
            Ok((format!("best at 128x128: {}", t.join(", ")), ok))
        },
    );
    add(
        "7",
        "At 256x256 and higher the GPU is the most efficient processing unit",
        None,
        &|ev| {
            let sizes = ev.at_least(256);
            if sizes.is_empty() {
                return Err("no size of 256x256 or more".into());
            }
            let mut lose = Vec::new();
            let mut n = 0;
            for s in sizes {
                for (scene, _) in table::scenes(ev.rows) {
                    let (c, cv, _, gv) = unit_best(ev, &scene, s)?;
                    n += 1;
                    if cv <= gv {
                        lose.push(format!("{scene} {} ({})", sz(s), c.name()));
                    }
                }
            }
            Ok((
                if lose.is_empty() {
                    format!("GPU best in all {n} scene-size pairs")
                } else {
                    format!("CPU best in {} of {n}: {}", lose.len(), lose.join(", "))
                },
                lose.is_empty(),
            ))
        },
    );
    add("7", "At small resolutions the Kd-tree and BVH are both more efficient than the uniform grid (CPU, 128x128)", None, &|ev| {
        let s = ev.size(128)?;
        let mut t = Vec::new();
        let mut ok = true;
        for (scene, n) in table::scenes(ev.rows) {
            if n <= 1 {
                continue;
            }
            let (k, b) = (ev.rel(&scene, CPU_KD, s)?, ev.rel(&scene, CPU_BVH, s)?);
            ok &= k < 1.0 && b < 1.0;
            t.push(format!("{scene}: kd {} bvh {}", fmt_rel(k), fmt_rel(b)));
        }
        if t.is_empty() {
            return Err("no scene beyond the Single Triangle".into());
        }
        Ok((format!("relative to the CPU grid: {}", t.join(", ")), ok))
    });
    add("7", "The uniform grid's cost per frame grows with the triangle count; the BVH's stays nearly constant (GPU, largest size)", None, &|ev| {
        let s = ev.largest()?;
        let scenes: Vec<(String, u64)> = table::scenes(ev.rows).into_iter().filter(|x| x.1 > 1).collect();
        if scenes.len() < 3 {
            return Err("fewer than three scenes beyond the Single Triangle".into());
        }
        let vals = |c: Config| -> std::result::Result<Vec<f64>, String> { scenes.iter().map(|x| ev.val(&x.0, c, s)).collect() };
        let (g, b) = (vals(GPU_GRID)?, vals(GPU_BVH)?);
        let rho = spearman(&scenes.iter().map(|x| x.1 as f64).collect::<Vec<_>>(), &g);
        let spread = |v: &[f64]| v.iter().copied().fold(0.0, f64::max) / v.iter().copied().fold(f64::INFINITY, f64::min);
        Ok((
            format!("{}: gpu-grid rank correlation with triangles {rho:.2}; largest/smallest gpu-grid {}, gpu-bvh {}", sz(s), fmt_rel(spread(&g)), fmt_rel(spread(&b))),
            rho > 0.0 && spread(&b) < spread(&g),
        ))
    });
    out
}

/// Spearman's rank correlation (no ties expected).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let n = a.len() as f64;
    let d2: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - y).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "—".into())
}

fn sci(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "—".into())
}

/// Write `report.md` into the run directory.
pub fn write(run: &Run, figs: &[FigureInfo], table71: &[TableRow]) -> Result<PathBuf> {
    let s = &run.settings;
    let m = &run.machine;
    let rows = &run.rows;
    let mut o = String::new();
    let _ = writeln!(o, "# wattcast: {}", s.label);
    let _ = writeln!(o);
    let _ = writeln!(
        o,
        "The thesis' energy and time study (chapters 5 and 6) as run on this machine. Created {}; directory `{}`.",
        s.created,
        run.dir.display()
    );
    let _ = writeln!(o);
    let energy_any = rows.iter().any(|r| r.joules_per_frame.is_some());
    let measure = table::measure_for(rows.iter().filter(|r| r.unit != "opengl"), s.subtract_idle);
    if !measure.is_energy() {
        let why = if energy_any {
            "some cells have no energy".to_string()
        } else {
            crate::energy::why_none(&m.meters)
        };
        let _ = writeln!(
            o,
            "> **Energy was not measured on this run** ({why}). The figures, Table 7-1 and the comparison with the thesis below are drawn from **time per frame** instead, and say so. No energy figure here is a measurement unless its column says `measured`."
        );
        let _ = writeln!(o);
    }
    if let Some(gl) = &m.gl {
        if gl.renderer.to_lowercase().contains("llvmpipe")
            || gl.renderer.to_lowercase().contains("softpipe")
        {
            let _ = writeln!(
                o,
                "> **The GPU configurations ran on `{}`, Mesa's software rasteriser on the CPU**, not on a graphics processor: their numbers measure the fragment-shader algorithms on CPU cores, and the CPU-against-GPU comparisons of the thesis do not carry over.",
                gl.renderer
            );
            let _ = writeln!(o);
        }
    }

    // Settings.
    let _ = writeln!(o, "## Settings");
    let _ = writeln!(o);
    let _ = writeln!(o, "| setting | value |");
    let _ = writeln!(o, "|---|---|");
    let _ = writeln!(o, "| scenes | {} |", s.scenes.join(", "));
    let _ = writeln!(o, "| configurations | {} |", s.configs.join(", "));
    let _ = writeln!(
        o,
        "| viewport sizes | {} |",
        s.sizes
            .iter()
            .map(|z| size_name(z[0], z[1]))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        o,
        "| frames per cell | {}{}, at least {}, after {} warm-up frame(s); camera turning 1 degree per frame (the thesis: 300 s per cell) |",
        s.duration_s.map(|d| format!("{d} s")).unwrap_or_default(),
        s.frames.map(|f| format!("{}{f} frames", if s.duration_s.is_some() { " or " } else { "" })).unwrap_or_default(),
        s.min_frames,
        s.warmup
    );
    let _ = writeln!(
        o,
        "| meter | {} at {} readings per second; idle baseline {} s before and after{} |",
        s.meter,
        s.sample_hz,
        s.idle_s,
        if s.subtract_idle { ", subtracted" } else { "" }
    );
    let _ = writeln!(o, "| GPU | {}; {} loop iterations per pass, at most {} passes; data textures at most {} wide |", if s.gpu_resume { "unfinished rays resume in further passes" } else { "one pass per frame (--no-resume, as the thesis measured)" }, s.iters_per_pass, s.max_passes, s.max_tex_width);
    let _ = writeln!(
        o,
        "| CPU | {} |",
        s.threads
            .map(|t| format!("{t} threads"))
            .unwrap_or_else(|| "one thread per core".into())
    );
    let _ = writeln!(o, "| structures | grid density {}, Kd-tree leaves of at most {} triangles, Kd-tree depth {} |", s.grid_density, s.kd_leaf_size, s.kd_max_depth.map(|d| d.to_string()).unwrap_or_else(|| "round(8 + 1.3 log2 n)".into()));
    let _ = writeln!(
        o,
        "| naive caster | only where triangles x pixels <= {} ray-triangle tests per frame |",
        s.naive_budget
    );
    let thesis = s.build == "faithful"
        && s.cpu_traversal == "scalar"
        && s.gpu_traversal == "thesis"
        && !s.skip;
    let _ = writeln!(
        o,
        "| builds and traversals | {}: --build {}, --cpu-traversal {}, --gpu-traversal {}, {} |",
        if thesis {
            "the thesis'"
        } else {
            "NOT the thesis' (faster options beside it; the thesis' findings below were measured with its own)"
        },
        s.build,
        s.cpu_traversal,
        s.gpu_traversal,
        if s.skip {
            "--skip (no ray outside the scene's screen rectangle)"
        } else {
            "every pixel cast"
        }
    );
    let _ = writeln!(o);

    // Machine.
    let _ = writeln!(o, "## Machine");
    let _ = writeln!(o);
    let _ = writeln!(o, "| | |");
    let _ = writeln!(o, "|---|---|");
    let _ = writeln!(
        o,
        "| CPU | {} ({} logical CPUs) |",
        m.cpu_model, m.logical_cpus
    );
    let _ = writeln!(
        o,
        "| memory | {} |",
        m.memory_gib
            .map(|g| format!("{g:.1} GiB"))
            .unwrap_or_else(|| "unknown".into())
    );
    let _ = writeln!(o, "| system | {}, {} |", m.os, m.kernel);
    match (&m.gl, &m.gl_unavailable) {
        (Some(gl), _) => {
            let _ = writeln!(o, "| GL renderer | {} |", gl.renderer);
            let _ = writeln!(o, "| GL vendor | {} |", gl.vendor);
            let _ = writeln!(
                o,
                "| GL version (driver) | {} (GLSL {}) |",
                gl.version, gl.glsl
            );
            let _ = writeln!(o, "| EGL device | {} |", gl.egl_device);
        }
        (None, Some(r)) => {
            let _ = writeln!(o, "| GL | no context: {r} (GPU and OpenGL cells skipped) |");
        }
        _ => {
            let _ = writeln!(o, "| GL | not opened (no GPU configuration) |");
        }
    }
    let _ = writeln!(
        o,
        "| wattcast | {} (commit {}) |",
        m.crate_version, m.git_commit
    );
    let _ = writeln!(o, "| recorded | {} |", m.recorded);
    let _ = writeln!(o);

    // Meters.
    let _ = writeln!(o, "## Energy meters");
    let _ = writeln!(o);
    if m.meters.is_empty() {
        let _ = writeln!(o, "No meter was tried (`--meter none`).");
    } else {
        let _ = writeln!(o, "| meter | read | availability | what |");
        let _ = writeln!(o, "|---|---|---|---|");
        for ms in &m.meters {
            let _ = writeln!(
                o,
                "| {} | {} | {} | {} |",
                ms.name,
                if ms.used { "yes" } else { "no" },
                ms.availability.replace('|', "\\|"),
                ms.description.replace('|', "\\|")
            );
        }
        for ms in m.meters.iter().filter(|x| x.used) {
            for c in &ms.caveats {
                let _ = writeln!(o, "- {}: {c}", ms.name);
            }
        }
    }
    let _ = writeln!(o);
    let _ = writeln!(o, "### Idle baseline (thesis Figure 5-6)");
    let _ = writeln!(o);
    if run.idle.is_empty() {
        let _ = writeln!(
            o,
            "None taken{}.",
            if m.meters.iter().any(|x| x.used) {
                ""
            } else {
                ": no meter could be read"
            }
        );
    } else {
        for i in &run.idle {
            let _ = writeln!(
                o,
                "- {} ({}, {:.1} s): {}",
                i.when,
                i.started,
                i.seconds,
                match (i.watts, &i.reason) {
                    (Some(w), _) => format!("{w:.2} W"),
                    (None, Some(r)) => format!("not measured: {r}"),
                    _ => "not measured".into(),
                }
            );
        }
    }
    let _ = writeln!(o);

    // Cells.
    let n = |st: &str| rows.iter().filter(|r| r.status == st).count();
    let inc = rows.iter().filter(|r| r.ok() && !r.complete()).count();
    let _ = writeln!(o, "## Cells");
    let _ = writeln!(o);
    let _ = writeln!(
        o,
        "{} cells: {} measured ({} with unfinished rays), {} skipped, {} failed. Energy: {} cells measured.",
        rows.len(),
        n("ok"),
        inc,
        n("skipped"),
        n("failed"),
        rows.iter().filter(|r| r.joules_per_frame.is_some()).count()
    );
    let _ = writeln!(o);
    let notok: Vec<&Row> = rows.iter().filter(|r| !r.ok() || !r.complete()).collect();
    if !notok.is_empty() {
        // Naive cells skipped by the budget: one line per scene.
        // Per scene: the configurations, the sizes, the fewest tests per frame.
        type Skips = (String, Vec<String>, Vec<(u32, u32)>, u64);
        let mut naive: Vec<Skips> = Vec::new();
        let mut others: Vec<&Row> = Vec::new();
        for r in notok {
            if r.status == "skipped" && r.reason.starts_with("naive:") {
                let tests = r.triangles * r.pixels;
                let k = match naive.iter().position(|x| x.0 == r.scene) {
                    Some(k) => k,
                    None => {
                        naive.push((r.scene.clone(), Vec::new(), Vec::new(), tests));
                        naive.len() - 1
                    }
                };
                let x = &mut naive[k];
                if !x.1.contains(&r.config) {
                    x.1.push(r.config.clone());
                }
                if !x.2.contains(&(r.width, r.height)) {
                    x.2.push((r.width, r.height));
                }
                x.3 = x.3.min(tests);
            } else {
                others.push(r);
            }
        }
        let all_sizes = table::sizes(rows);
        let _ = writeln!(o, "| cell | status | reason |");
        let _ = writeln!(o, "|---|---|---|");
        for (scene, configs, sizes, least) in &naive {
            let at = if sizes.len() == all_sizes.len() {
                "at every size".to_string()
            } else {
                format!(
                    "at {}",
                    sizes.iter().map(|&z| sz(z)).collect::<Vec<_>>().join(", ")
                )
            };
            let _ = writeln!(
                o,
                "| {scene}: {} {at} | skipped | naive: at least {least} ray-triangle tests per frame, over --naive-budget {} (the thesis' BasicAS did not finish the 11k-triangle Toy Scene in its 5 minutes) |",
                configs.join(", "),
                s.naive_budget
            );
        }
        for r in others {
            let (st, why) = if r.ok() {
                (
                    "incomplete",
                    format!(
                        "{} rays unfinished over {} frames",
                        r.unfinished.unwrap_or(0),
                        r.unfinished_frames.unwrap_or(0)
                    ),
                )
            } else {
                (r.status.as_str(), r.reason.clone())
            };
            let _ = writeln!(
                o,
                "| {} {} {}x{} | {st} | {} |",
                r.scene,
                r.config,
                r.width,
                r.height,
                why.replace('|', "\\|")
            );
        }
        let _ = writeln!(o);
    }
    let energies: Vec<&Row> = rows
        .iter()
        .filter(|r| r.ok() && r.joules_per_frame.is_none())
        .collect();
    if !energies.is_empty() {
        let mut reasons: Vec<String> = energies
            .iter()
            .map(|r| {
                r.energy
                    .strip_prefix("unavailable: ")
                    .unwrap_or(&r.energy)
                    .to_string()
            })
            .collect();
        reasons.sort();
        reasons.dedup();
        let _ = writeln!(
            o,
            "Energy of {} measured cells is unavailable: {}.",
            energies.len(),
            reasons.join("; ")
        );
        let _ = writeln!(o);
    }

    // Results per scene.
    let _ = writeln!(o, "## Results");
    let _ = writeln!(o);
    let _ = writeln!(o, "Seconds per frame{} per cell; `—` where the cell was skipped, failed or left rays unfinished. All columns are in `results.csv`; per-frame records in `frames/`.", if energy_any { " and joules per frame" } else { "" });
    let _ = writeln!(o);
    let configs = table::configs(rows);
    for (scene, tris) in table::scenes(rows) {
        let _ = writeln!(
            o,
            "### {} ({tris} triangle{})",
            scene_title(&scene),
            if tris == 1 { "" } else { "s" }
        );
        let _ = writeln!(o);
        let _ = write!(o, "| size |");
        for c in &configs {
            let _ = write!(o, " {} |", c.name());
        }
        let _ = writeln!(o);
        let _ = write!(o, "|---|");
        for _ in &configs {
            let _ = write!(o, "---|");
        }
        let _ = writeln!(o);
        for szv in table::sizes(rows) {
            let _ = write!(o, "| {} |", sz(szv));
            for c in &configs {
                let cell = match table::find(rows, &scene, &c.name(), szv) {
                    Some(r) if r.complete() => {
                        let mut t = format!("{:.4} s", r.s_per_frame.unwrap_or(f64::NAN));
                        if let Some(j) = r.joules_per_frame {
                            let _ = write!(t, ", {j:.3} J");
                        }
                        if r.passes_max.unwrap_or(1) > 1 {
                            let _ = write!(t, " ({} passes)", r.passes_max.unwrap_or(0));
                        }
                        t
                    }
                    _ => "—".into(),
                };
                let _ = write!(o, " {cell} |");
            }
            let _ = writeln!(o);
        }
        let _ = writeln!(o);
    }

    // Figures.
    let _ = writeln!(o, "## Figures");
    let _ = writeln!(o);
    let _ = writeln!(o, "PNG and SVG in `figures/`. OpenGL: blue dot on a dashed blue line; CPU: green square; GPU: purple triangle; grid orange, Kd-tree green, BVH blue, naive pink.");
    let _ = writeln!(o);
    for f in figs {
        let _ = writeln!(o, "### {}", f.title);
        let _ = writeln!(o);
        let _ = writeln!(
            o,
            "![{}]({}) ([SVG]({}))",
            f.thesis.as_deref().unwrap_or("figure"),
            f.png,
            f.svg
        );
        let _ = writeln!(o);
    }

    // Table 7-1.
    let _ = writeln!(o, "## Table 7-1: expected cost on devices (Equation 6-1)");
    let _ = writeln!(o);
    let _ = writeln!(o, "For each device the test size nearest its pixel count; the configuration whose worst result over the scenes is best (section 6.2); its mean over the scenes other than the Single Triangle scaled by pixels (Equation 6-1). The thesis' own values are beside ours; they were measured on the battery of the thesis' Dell Inspiron E1705 laptop (Intel T2300 at 1.66 GHz, GeForce Go 7800).");
    let _ = writeln!(o);
    let _ = writeln!(o, "| device | screen | test size | chosen (by) | J/frame | frames/s | thesis: structure, J/frame, frames/s | note |");
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|");
    for t in table71 {
        let _ = writeln!(
            o,
            "| {} ({}) | {} | {} | {} ({}) | {} | {} | {} | {} |",
            t.device,
            t.era,
            t.screen,
            t.test_size,
            if t.structure.is_empty() {
                "—"
            } else {
                &t.structure
            },
            t.chosen_by,
            opt(t.joules_per_frame, 2),
            opt(t.fps, 2),
            if t.thesis_structure.is_empty() {
                "—".to_string()
            } else {
                format!(
                    "{}, {}, {}",
                    t.thesis_structure,
                    opt(t.thesis_joules_per_frame, 2),
                    opt(t.thesis_fps, 2)
                )
            },
            t.note
        );
    }
    let _ = writeln!(o);
    let _ = writeln!(
        o,
        "The choice at each size, with every candidate's worst result:"
    );
    let _ = writeln!(o);
    for szv in table::sizes(rows) {
        let ch = table::choose(rows, szv, &|_| true, s.subtract_idle);
        let _ = writeln!(
            o,
            "- {} ({}): {}{}",
            sz(szv),
            ch.measure,
            ch.ranking
                .iter()
                .map(|r| format!("{} {:.3e} ({})", r.config, r.worst, r.worst_scene))
                .collect::<Vec<_>>()
                .join(", "),
            if ch.excluded.is_empty() {
                String::new()
            } else {
                format!(
                    "; left out: {}",
                    ch.excluded
                        .iter()
                        .map(|(c, w)| format!("{c} ({w})"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        );
    }
    let _ = writeln!(o);

    // Findings.
    let f = findings(run);
    let agree = f.iter().filter(|x| x.verdict == Verdict::Agrees).count();
    let differ = f.iter().filter(|x| x.verdict == Verdict::Differs).count();
    let _ = writeln!(o, "## The thesis' findings, side by side");
    let _ = writeln!(o);
    let _ = writeln!(
        o,
        "Compared on {}{}. An approximate number agrees within a factor of 1.5; ranges and bounds are checked as stated; \"best\" is among the ray casters whose frames rendered every ray. {agree} agree, {differ} differ, {} could not be compared.",
        measure.noun(),
        if measure.is_energy() { "" } else { " (energy was not measured: every measured value below is time)" },
        f.len() - agree - differ
    );
    let _ = writeln!(o);
    let _ = writeln!(o, "| § | the thesis | measured here | verdict |");
    let _ = writeln!(o, "|---|---|---|---|");
    for x in &f {
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} |",
            x.section,
            x.thesis.replace('|', "\\|"),
            x.measured.replace('|', "\\|"),
            x.verdict.text()
        );
    }
    let _ = writeln!(o);

    // The model.
    let modelled: Vec<&Row> = rows
        .iter()
        .filter(|r| r.model_joules_per_frame.is_some())
        .collect();
    if !modelled.is_empty() {
        let _ = writeln!(o, "## Modelled energy (not a measurement)");
        let _ = writeln!(o);
        let _ = writeln!(o, "{}. In `results.csv` as `model_joules_per_frame`, CPU cells only, never mixed with measured joules.", crate::energy::model::LABEL);
        let _ = writeln!(o);
        let cpu: Vec<Config> = table::configs(rows)
            .into_iter()
            .filter(|c| matches!(c, Config::Cpu(_)))
            .collect();
        let _ = write!(o, "| scene | size |");
        for c in &cpu {
            let _ = write!(o, " {} model J/frame (measured) |", c.name());
        }
        let _ = writeln!(o);
        let _ = write!(o, "|---|---|");
        for _ in &cpu {
            let _ = write!(o, "---|");
        }
        let _ = writeln!(o);
        for (scene, _) in table::scenes(rows) {
            for szv in table::sizes(rows) {
                let _ = write!(o, "| {scene} | {} |", sz(szv));
                for c in &cpu {
                    let cell = table::find(rows, &scene, &c.name(), szv)
                        .filter(|r| r.model_joules_per_frame.is_some())
                        .map(|r| {
                            format!(
                                "{} ({})",
                                sci(r.model_joules_per_frame),
                                sci(r.joules_per_frame)
                            )
                        })
                        .unwrap_or_else(|| "—".into());
                    let _ = write!(o, " {cell} |");
                }
                let _ = writeln!(o);
            }
        }
        let _ = writeln!(o);
    }
    let p = run.dir.join("report.md");
    super::results::atomic_write(&p, o.as_bytes())?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_and_ranks() {
        assert!(near(1.6, 1.6) && near(2.3, 1.6) && !near(2.5, 1.6) && !near(1.0, 1.6));
        assert!((spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    }
}
