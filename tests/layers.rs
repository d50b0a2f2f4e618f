//! The architecture, checked: every module of `src/` imports only from the layers below its
//! own (the table is `wattcast::LAYERS`), and no function outside a test module is longer
//! than [`MAX_FN_LINES`] lines.
//!
//! An import is any `crate::name` path in the source, doc links included (a doc link up a
//! layer is a dependency a reader has to follow). Test modules (`#[cfg(test)] mod ...`) are
//! left out: they may build their cases with anything.

use std::path::{Path, PathBuf};

/// The longest function allowed outside test modules.
const MAX_FN_LINES: usize = 150;

/// Every `.rs` file under `dir`, with its path relative to `src/`.
fn sources(dir: &Path, rel: &Path, out: &mut Vec<(PathBuf, String)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let (p, name) = (e.path(), e.file_name());
        if p.is_dir() {
            sources(&p, &rel.join(&name), out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push((rel.join(&name), std::fs::read_to_string(&p).unwrap()));
        }
    }
}

fn src_files() -> Vec<(PathBuf, String)> {
    let mut v = Vec::new();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    sources(&src, Path::new(""), &mut v);
    assert!(v.len() > 20, "found only {} files under src/", v.len());
    v
}

/// The top-level module a file under `src/` belongs to (`None` for `lib.rs` and `main.rs`).
fn top_module(rel: &Path) -> Option<String> {
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    match first.strip_suffix(".rs") {
        Some("lib" | "main") => None,
        Some(stem) => Some(stem.to_string()),
        None => Some(first),
    }
}

/// The lines of `text` outside `#[cfg(test)]` modules, numbered from 1.
fn non_test_lines(text: &str) -> Vec<(usize, &str)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let is_test_mod = lines[k].trim() == "#[cfg(test)]"
            && lines
                .get(k + 1)
                .is_some_and(|l| l.trim_start().starts_with("mod ") || l.contains(" mod "));
        if is_test_mod {
            k = block_end(&lines, k + 1) + 1;
            continue;
        }
        out.push((k + 1, lines[k]));
        k += 1;
    }
    out
}

/// Braces counted without string literals and line comments.
fn braces(line: &str) -> (usize, usize) {
    let code = line.split("//").next().unwrap_or("");
    let mut in_str = false;
    let (mut open, mut close, mut prev) = (0, 0, ' ');
    for c in code.chars() {
        match c {
            '"' if prev != '\\' => in_str = !in_str,
            '{' if !in_str && prev != '\'' => open += 1,
            '}' if !in_str && prev != '\'' => close += 1,
            _ => {}
        }
        prev = c;
    }
    (open, close)
}

/// The line where the block that opens at or after `start` closes.
fn block_end(lines: &[&str], start: usize) -> usize {
    let (mut depth, mut opened) = (0usize, false);
    for (k, l) in lines.iter().enumerate().skip(start) {
        let (o, c) = braces(l);
        depth += o;
        opened |= o > 0;
        depth = depth.saturating_sub(c);
        if opened && depth == 0 {
            return k;
        }
        if !opened && l.trim_end().ends_with(';') {
            return k;
        }
    }
    lines.len().saturating_sub(1)
}

fn rank(layers: &[(u8, &[&str])], module: &str) -> Option<u8> {
    layers
        .iter()
        .find(|(_, ms)| ms.contains(&module))
        .map(|(r, _)| *r)
}

/// Every import of a higher layer, or of another module of the same rank, in `files`.
fn violations(layers: &[(u8, &[&str])], files: &[(PathBuf, String)]) -> Vec<String> {
    let mut bad = Vec::new();
    for (rel, text) in files {
        let Some(me) = top_module(rel) else { continue };
        let Some(my_rank) = rank(layers, &me) else {
            bad.push(format!(
                "src/{}: module '{me}' is in no layer",
                rel.display()
            ));
            continue;
        };
        for (n, line) in non_test_lines(text) {
            for (at, _) in line.match_indices("crate::") {
                let word: String = line[at + 7..]
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                let Some(r) = rank(layers, &word) else {
                    continue;
                };
                if word != me && r >= my_rank {
                    bad.push(format!(
                        "src/{}:{n}: '{me}' (layer {my_rank}) uses crate::{word} (layer {r})",
                        rel.display()
                    ));
                }
            }
        }
    }
    bad
}

/// Functions outside test modules longer than `max` lines, as "file:line name (N lines)".
fn long_functions(files: &[(PathBuf, String)], max: usize) -> Vec<String> {
    let mut long = Vec::new();
    for (rel, text) in files {
        let all: Vec<&str> = text.lines().collect();
        for (n, line) in non_test_lines(text) {
            let t = line.trim_start();
            let Some(at) = t.find("fn ") else { continue };
            let head = &t[..at];
            let is_item = head.split_whitespace().all(|w| {
                [
                    "pub",
                    "pub(crate)",
                    "pub(super)",
                    "const",
                    "unsafe",
                    "async",
                    "extern",
                ]
                .contains(&w)
                    || w.starts_with("\"")
            });
            if !is_item || t.starts_with("//") {
                continue;
            }
            let end = block_end(&all, n - 1);
            let len = end + 2 - n;
            if len > max {
                let name: String = t[at + 3..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                long.push(format!("src/{}:{n} {name} ({len} lines)", rel.display()));
            }
        }
    }
    long
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let bad = violations(wattcast::LAYERS, &src_files());
    assert!(bad.is_empty(), "upward imports:\n{}", bad.join("\n"));
}

#[test]
fn every_top_level_module_is_in_the_layer_table() {
    let mut tops: Vec<String> = src_files()
        .iter()
        .filter_map(|(p, _)| top_module(p))
        .collect();
    tops.dedup();
    for t in tops {
        assert!(rank(wattcast::LAYERS, &t).is_some(), "{t} is in no layer");
    }
}

#[test]
fn no_function_outside_tests_is_longer_than_the_limit() {
    let long = long_functions(&src_files(), MAX_FN_LINES);
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines:\n{}",
        long.join("\n")
    );
}

/// The check itself fails on an upward import, on a sibling import and on a long function,
/// and passes a downward import and a test module's upward one.
#[test]
fn the_checks_catch_what_they_are_for() {
    let layers: &[(u8, &[&str])] = &[(0, &["base"]), (1, &["cpu", "gpu"]), (2, &["app"])];
    let file = |p: &str, t: &str| (PathBuf::from(p), t.to_string());
    let up = [file("base/geom.rs", "use crate::app::cli::run;\n")];
    assert_eq!(
        violations(layers, &up).len(),
        1,
        "an upward import is caught"
    );
    let sibling = [file("cpu/mod.rs", "use crate::gpu::GpuSession;\n")];
    assert_eq!(
        violations(layers, &sibling).len(),
        1,
        "a sibling import is caught"
    );
    let ok = [
        file(
            "app/cli.rs",
            "use crate::base::geom::Ray;\nuse crate::cpu;\n",
        ),
        file(
            "base/x.rs",
            "fn f() {}\n#[cfg(test)]\nmod tests {\n    use crate::app::cli;\n}\n",
        ),
    ];
    assert!(
        violations(layers, &ok).is_empty(),
        "{:?}",
        violations(layers, &ok)
    );
    let body = "    let x = 1;\n".repeat(5);
    let long = [file(
        "base/y.rs",
        &format!("pub fn long() {{\n{body}}}\nfn short() {{}}\n"),
    )];
    assert_eq!(long_functions(&long, 6).len(), 1);
    assert!(long_functions(&long, 7).is_empty());
}
