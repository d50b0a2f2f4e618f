//! The stress table, the notes under it and the one-line verdict.

use super::restart::KdRule;
use super::{Case, Must, Row};
use crate::accel::{Kind, Method};
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::study::config::Unit;

/// Format the table of `rows`.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<20} {:<4} {:<13} {:<8} {:<10} {:>7} {:>7} {:>10} {:<7} {:>8}\n",
        "case",
        "unit",
        "structure",
        "build",
        "intersect",
        "rays",
        "wrong",
        "unfinished",
        "verdict",
        "ms"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<20} {:<4} {:<13} {:<8} {:<10} {:>7} {:>7} {:>10} {:<7} {:>8.1}\n",
            r.case,
            r.setup.unit().name(),
            r.setup.structure(),
            r.setup.method.name(),
            r.setup.intersect.name(),
            r.rays,
            r.wrong,
            r.unfinished,
            r.verdict,
            r.ms
        ));
    }
    s
}

/// The catalogue as `--list` prints it: construction, what it exposes, expected outcome.
pub fn list(cases: &[Case]) -> String {
    let mut s = String::new();
    for c in cases {
        let must = match c.must {
            Must::All => "must (all configurations)",
            Must::Watertight => "must (watertight), report (Möller–Trumbore)",
            Must::MtOnly => "must (Möller–Trumbore), report (watertight)",
            Must::Report => "report",
        };
        s.push_str(&format!(
            "{}\n  construction: {}\n  exposes: {}\n  expected: {}\n  {}\n\n",
            c.name, c.construction, c.exposes, c.expected, must
        ));
    }
    s
}

/// The notes under the table: the Kd-restart readings (case 12) and where Möller–Trumbore
/// fails what the watertight test must pass.
pub fn notes(rows: &[Row]) -> Vec<String> {
    let mut out: Vec<String> = KdRule::ALL
        .into_iter()
        .filter_map(|rule| restart_note(rows, rule))
        .collect();
    out.extend(mt_notes(rows));
    out
}

/// How the rows of `rule` compare with the stack traversal on the same tree and test.
fn restart_note(rows: &[Row], rule: KdRule) -> Option<String> {
    let stack_row = |case: &str| {
        rows.iter().find(|r| {
            let s = &r.setup;
            r.case == case
                && s.unit() == Unit::Cpu
                && s.kind() == Kind::Kd
                && s.method == Method::Faithful
                && s.intersect == Intersect::Mt
                && s.kd_rule.is_none()
        })
    };
    let mine: Vec<&Row> = rows
        .iter()
        .filter(|r| r.setup.kd_rule == Some(rule))
        .collect();
    if mine.is_empty() {
        return None;
    }
    let rays: usize = mine.iter().map(|r| r.rays).sum();
    // (case, wrong beyond the stack traversal's, unfinished beyond it)
    let mut worse: Vec<(&str, usize, usize)> = mine
        .iter()
        .map(|r| {
            let (w, u) = stack_row(&r.case).map_or((0, 0), |k| (k.wrong, k.unfinished));
            (
                r.case.as_str(),
                r.wrong.saturating_sub(w),
                r.unfinished.saturating_sub(u),
            )
        })
        .filter(|x| x.1 + x.2 > 0)
        .collect();
    let wrong: usize = worse.iter().map(|x| x.1).sum();
    let unf: usize = worse.iter().map(|x| x.2).sum();
    worse.sort_by_key(|x| std::cmp::Reverse(x.1 + x.2));
    let most: Vec<String> = worse
        .iter()
        .take(4)
        .map(|(c, w, u)| format!("{c} {w}+{u}"))
        .collect();
    Some(format!(
        "case 12, {}: {wrong} more wrong and {unf} more unfinished than the stack traversal (cpu/kd/faithful/mt) over {rays} rays, in {} of {} cases{}: {}",
        rule.name(),
        worse.len(),
        mine.len(),
        if most.is_empty() {
            String::new()
        } else {
            format!(" (most: {})", most.join(", "))
        },
        rule.explains()
    ))
}

/// Must-watertight cases: how far the Möller–Trumbore configurations fall short.
fn mt_notes(rows: &[Row]) -> Vec<String> {
    let mt = |r: &Row| r.setup.intersect == Intersect::Mt && r.setup.kd_rule.is_none();
    let mut out = Vec::new();
    let mut seen: Vec<&str> = Vec::new();
    for r in rows {
        // A Möller–Trumbore row that is not a must where the watertight ones are.
        if !mt(r) || r.must || r.wrong == 0 || seen.contains(&r.case.as_str()) {
            continue;
        }
        let wt_must = rows
            .iter()
            .any(|w| w.case == r.case && w.setup.intersect == Intersect::Watertight && w.must);
        if !wt_must {
            continue;
        }
        seen.push(&r.case);
        let per: Vec<String> = rows
            .iter()
            .filter(|m| m.case == r.case && mt(m))
            .map(|m| {
                format!(
                    "{}/{}{} {:.3}%",
                    m.setup.unit().name(),
                    m.setup.structure(),
                    if m.setup.method == Method::Sah {
                        "-sah"
                    } else {
                        ""
                    },
                    100.0 * m.wrong as f64 / m.rays.max(1) as f64
                )
            })
            .collect();
        out.push(format!(
            "mt misses on watertight-must case {}: {}",
            r.case,
            per.join(", ")
        ));
    }
    out
}

/// `Ok` when every "must" row passed, else one line naming the failures.
pub fn summarise(rows: &[Row]) -> Result<()> {
    let fails: Vec<String> = rows
        .iter()
        .filter(|r| r.verdict == "FAIL")
        .map(|r| {
            format!(
                "{}/{} ({} wrong, {} unfinished)",
                r.case,
                r.setup.name(),
                r.wrong,
                r.unfinished
            )
        })
        .collect();
    let reported = rows.iter().filter(|r| r.verdict == "report").count();
    println!(
        "stress: {} rows, {} must rows, {} failed, {} reported differences",
        rows.len(),
        rows.iter().filter(|r| r.must).count(),
        fails.len(),
        reported
    );
    if fails.is_empty() {
        Ok(())
    } else {
        Err(Error::other(format!(
            "stress: {} must cases failed: {}",
            fails.len(),
            fails.join(", ")
        )))
    }
}
