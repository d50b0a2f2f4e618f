//! The stress configurations (unit x structure x build x intersection test, and the CPU
//! Kd-restart rows of case 12) and the selection a run makes of them.

use super::restart::KdRule;
use super::{Case, Must};
use crate::accel::{Kind, Method};
use crate::base::intersect::Intersect;
use crate::study::accuracy::Filters;
use crate::study::config::{Config, Unit};

/// One configuration of the stress table: a [`Config`] (a unit and a structure) with its
/// build and intersection test and, for the CPU Kd-restart rows of case 12, the rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Setup {
    pub config: Config,
    pub method: Method,
    pub intersect: Intersect,
    /// `Some`: a CPU Kd-restart traversal with this rule instead of the Kd-tree's own.
    pub kd_rule: Option<KdRule>,
}

impl Setup {
    fn new(config: Config, method: Method, intersect: Intersect) -> Setup {
        Setup {
            config,
            method,
            intersect,
            kd_rule: None,
        }
    }

    /// Every configuration, CPU first.
    pub fn all() -> Vec<Setup> {
        // Every structure's faithful build, then the SAH builds (kd and bvh).
        let faithful = Kind::ALL.map(|k| (k, Method::Faithful));
        let cpu = faithful
            .into_iter()
            .chain([Kind::Kd, Kind::Bvh].map(|k| (k, Method::Sah)));
        let mut v = Vec::new();
        for intersect in Intersect::ALL {
            for (kind, method) in cpu.clone() {
                v.push(Setup::new(Config::Cpu(kind), method, intersect));
            }
        }
        for rule in KdRule::ALL {
            v.push(Setup {
                kd_rule: Some(rule),
                ..Setup::new(Config::Cpu(Kind::Kd), Method::Faithful, Intersect::Mt)
            });
        }
        for intersect in Intersect::ALL {
            for kind in Kind::ALL {
                v.push(Setup::new(Config::Gpu(kind), Method::Faithful, intersect));
            }
        }
        v
    }

    pub fn unit(&self) -> Unit {
        self.config.unit()
    }

    pub fn kind(&self) -> Kind {
        self.config.kind().expect("stress configurations cast rays")
    }

    /// The structure column: the structure's name, or the Kd-restart rule's.
    pub fn structure(&self) -> &'static str {
        self.kd_rule.map_or(self.kind().name(), KdRule::name)
    }

    /// `unit/structure/build/test`, e.g. `cpu/bvh/sah/watertight`.
    pub fn name(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            self.unit().name(),
            self.structure(),
            self.method.name(),
            self.intersect.name()
        )
    }

    /// A literal reading of the thesis' Kd rules: reported, never a must.
    pub fn literal(&self) -> bool {
        matches!(self.kd_rule, Some(r) if r != KdRule::Restart)
    }

    /// Whether `must` makes this configuration's row a must.
    pub fn must(&self, must: Must) -> bool {
        !self.literal()
            && match must {
                Must::All => true,
                Must::Watertight => self.intersect == Intersect::Watertight,
                Must::MtOnly => self.intersect == Intersect::Mt,
                Must::Report => false,
            }
    }
}

/// Which configurations and cases a run includes (the filters' `all`: every one).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Selection {
    /// Run only the cases whose name contains this.
    #[arg(long)]
    pub case: Option<String>,
    // The Kd-restart rows count as `kd`.
    #[command(flatten)]
    pub only: Filters,
    /// The GPU configurations' pipeline (--gpu-pipeline, --gpu-tiles).
    #[command(flatten)]
    pub pipeline: crate::study::config::PipelineArgs,
}

impl Selection {
    /// The CPU configurations only (what the test suite runs where no GPU is wanted).
    pub fn cpu() -> Selection {
        Selection {
            case: None,
            only: Filters::cpu(),
            pipeline: Default::default(),
        }
    }

    pub fn takes(&self, s: &Setup) -> bool {
        self.only.takes(s.unit(), s.kind(), s.method, s.intersect)
    }

    pub fn takes_case(&self, c: &Case) -> bool {
        self.case.as_deref().is_none_or(|f| c.name.contains(f))
    }

    pub fn configs(&self) -> Vec<Setup> {
        Setup::all().into_iter().filter(|c| self.takes(c)).collect()
    }
}
