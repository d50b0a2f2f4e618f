//! The architecture, checked: every module of `src/` imports only from the layers below its
//! own (the table is `wattcast::LAYERS`), and no function outside a test module is longer
//! than [`MAX_FN_LINES`] lines.
//!
//! An import is any `crate::name` path in the source, doc links included (a doc link up a
//! layer is a dependency a reader has to follow). Test modules (`#[cfg(test)] mod ...`) are
//! left out: they may build their cases with anything.
//!
//! Inside a layer, no two files of one folder import each other in a circle
//! ([`circles`]): each folder's files and subfolders are the nodes of a graph with an edge
//! wherever one names the other (`super::x`, `crate::gpu::x`, `super::super::x` from a
//! subfolder, doc links included); a subfolder is one node, its own files a graph of their
//! own. The folder's `mod.rs` is its root and no node: its items (the shared types and
//! options) are what the files below it are written against, and it declares and calls
//! them all, so edges to and from it say nothing about the files' order.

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

/// The module path of a file under `src/` (`gpu/fragment/mod.rs`: `[gpu, fragment]`).
fn module_path(rel: &Path) -> Vec<String> {
    let mut m: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = m.pop().unwrap_or_default();
    match last.strip_suffix(".rs") {
        Some("mod" | "lib" | "main") | None => {}
        Some(stem) => m.push(stem.to_string()),
    }
    m
}

/// The identifiers a path names after `at` in `line`: one (`x::...`), or the first of each
/// item of a brace group (`{x, y::z}`).
fn path_heads(line: &str, at: usize) -> Vec<String> {
    let rest = &line[at..];
    let ident = |s: &str| -> String {
        s.trim_start()
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    match rest.strip_prefix('{') {
        Some(group) => {
            let end = group.find('}').unwrap_or(group.len());
            group[..end].split(',').map(ident).collect()
        }
        None => vec![ident(rest)],
    }
}

/// Every module path a line names from the file of module `me`: `crate::a::b`, and
/// `super::...` (any number) resolved against `me`. Each named path is cut at a brace
/// group, so `super::{a, b}` gives `[..., a]` and `[..., b]`.
fn named_paths(me: &[String], line: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let code = line;
    for (at, _) in code.match_indices("crate::") {
        let mut p = Vec::new();
        let mut k = at + 7;
        loop {
            let heads = path_heads(code, k);
            if heads.len() != 1 || heads[0].is_empty() {
                for h in heads.into_iter().filter(|h| !h.is_empty()) {
                    let mut q = p.clone();
                    q.push(h);
                    out.push(q);
                }
                break;
            }
            k += code[k..].find(&heads[0]).unwrap() + heads[0].len();
            p.push(heads[0].clone());
            if !code[k..].starts_with("::") {
                out.push(p);
                break;
            }
            k += 2;
        }
    }
    let bytes = code.as_bytes();
    let mut k = 0;
    while let Some(at) = code[k..].find("super::") {
        let start = k + at;
        let boundary = start == 0
            || !(bytes[start - 1].is_ascii_alphanumeric()
                || bytes[start - 1] == b'_'
                || bytes[start - 1] == b':');
        if !boundary {
            k = start + 7;
            continue;
        }
        // `super` of module `a::b` (file a/b.rs or a/b/mod.rs) is `a`.
        let mut base: Vec<String> = me.to_vec();
        let mut j = start;
        let mut ups = 0;
        while code[j..].starts_with("super::") {
            ups += 1;
            j += 7;
        }
        base.truncate(base.len().saturating_sub(ups));
        for h in path_heads(code, j).into_iter().filter(|h| !h.is_empty()) {
            let mut q = base.clone();
            q.push(h);
            out.push(q);
        }
        k = j;
    }
    out
}

/// The import graph of each folder: for folder `f`, edges between the names of its files
/// and subfolders (not `mod.rs`), each with a line that makes it.
type Graphs =
    std::collections::BTreeMap<Vec<String>, std::collections::BTreeMap<(String, String), String>>;

fn folder_graphs(files: &[(PathBuf, String)]) -> Graphs {
    let mods: Vec<Vec<String>> = files.iter().map(|(rel, _)| module_path(rel)).collect();
    let is_child = |folder: &[String], name: &str| {
        mods.iter().any(|m| {
            m.len() > folder.len() && m[..folder.len()] == *folder && m[folder.len()] == name
        })
    };
    let mut graphs = Graphs::new();
    for ((rel, text), me) in files.iter().zip(&mods) {
        for (n, line) in non_test_lines(text) {
            for to in named_paths(me, line) {
                let common = me.iter().zip(&to).take_while(|(a, b)| a == b).count();
                if common >= me.len() || common >= to.len() {
                    continue; // a folder's root, or a path into the file itself
                }
                let folder = &me[..common];
                let (a, b) = (&me[common], &to[common]);
                if !is_child(folder, b) {
                    continue; // an item of the folder's mod.rs
                }
                graphs
                    .entry(folder.to_vec())
                    .or_default()
                    .entry((a.clone(), b.clone()))
                    .or_insert_with(|| format!("src/{}:{n}", rel.display()));
            }
        }
    }
    graphs
}

/// Every circle of imports between files of one folder, as "src/FOLDER: a -> b -> a
/// (src/...:line, ...)".
fn circles(files: &[(PathBuf, String)]) -> Vec<String> {
    let mut bad = Vec::new();
    for (folder, edges) in folder_graphs(files) {
        let next = |a: &str| -> Vec<String> {
            edges
                .keys()
                .filter(|(x, _)| x == a)
                .map(|(_, y)| y.clone())
                .collect()
        };
        let mut nodes: Vec<String> = edges.keys().map(|(a, _)| a.clone()).collect();
        nodes.dedup();
        for start in &nodes {
            // The shortest way back to `start`, breadth first.
            let mut prev = std::collections::BTreeMap::<String, String>::new();
            let mut queue = std::collections::VecDeque::from([start.clone()]);
            let mut found = None;
            while let Some(a) = queue.pop_front() {
                for b in next(&a) {
                    if b == *start {
                        found = Some(a.clone());
                        break;
                    }
                    if !prev.contains_key(&b) {
                        prev.insert(b.clone(), a.clone());
                        queue.push_back(b);
                    }
                }
                if found.is_some() {
                    break;
                }
            }
            let Some(mut last) = found else { continue };
            let mut cycle = vec![start.clone()];
            let mut back = vec![last.clone()];
            while let Some(p) = prev.get(&last).filter(|p| *p != start) {
                back.push(p.clone());
                last = p.clone();
            }
            cycle.extend(back.into_iter().rev());
            // Each circle once: reported from its smallest node.
            if cycle.iter().min() != Some(start) {
                continue;
            }
            cycle.push(start.clone());
            let wheres: Vec<&str> = cycle
                .windows(2)
                .map(|w| edges[&(w[0].clone(), w[1].clone())].as_str())
                .collect();
            bad.push(format!(
                "src/{}: {} ({})",
                folder.join("/"),
                cycle.join(" -> "),
                wheres.join(", ")
            ));
        }
    }
    bad
}

/// The circles outside `gpu/` that were there when the check was written (issue 24 asked
/// for `gpu/`): refused the day they are gone from this list, and the list is checked to
/// hold no circle that has been broken since, so it only shrinks.
const KNOWN_CIRCLES: &[&str] = &[
    "src/accel: bvh -> packet -> bvh",
    "src/accel: kdtree -> packet -> kdtree",
    "src/accel/kdtree: fast_build -> sah -> fast_build",
    "src/base: camera -> upscale -> camera",
    "src/study: bench -> results -> bench",
    "src/study: figures -> report -> figures",
    "src/study: lock -> results -> lock",
];

#[test]
fn no_two_files_of_a_folder_import_each_other_in_a_circle() {
    let found = circles(&src_files());
    let known = |c: &str| {
        KNOWN_CIRCLES
            .iter()
            .any(|k| c.split(" (").next() == Some(*k))
    };
    let new: Vec<&String> = found.iter().filter(|c| !known(c)).collect();
    assert!(
        new.is_empty(),
        "import circles:\n{}",
        new.iter()
            .map(|c| c.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
    for k in KNOWN_CIRCLES {
        assert!(
            !k.starts_with("src/gpu") && found.iter().any(|c| c.starts_with(&format!("{k} ("))),
            "{k}: no longer a circle (or in gpu/, which has none): take it off KNOWN_CIRCLES"
        );
    }
}

/// The circle check catches a made-up circle between two files of `gpu/` (through
/// `super::` one way and `crate::gpu::` the other) and one of three files, one of them a
/// subfolder reached by `super::super::`; and lets a file and its folder's mod.rs import
/// each other.
#[test]
fn the_circle_check_catches_a_circle() {
    let file = |p: &str, t: &str| (PathBuf::from(p), t.to_string());
    let two = [
        file(
            "gpu/mod.rs",
            "pub mod passes;\npub mod raster;\nuse passes::cast;\n",
        ),
        file(
            "gpu/passes.rs",
            "use super::raster::RASTER;\nuse super::GpuFrame;\n",
        ),
        file(
            "gpu/raster.rs",
            "use crate::gpu::passes::{quad, Targets};\n",
        ),
    ];
    let bad = circles(&two);
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(
        bad[0].starts_with("src/gpu: passes -> raster -> passes"),
        "{bad:?}"
    );
    let three = [
        file("gpu/record.rs", "use super::{targets::Targets, gl};\n"),
        file(
            "gpu/targets.rs",
            "/// See [`crate::gpu::fragment::cast`].\n",
        ),
        file("gpu/fragment/mod.rs", "use super::record::HIT_T;\n"),
        file("gpu/fragment/ring.rs", "use super::super::record::HIT_T;\n"),
        file("gpu/gl.rs", "\n"),
    ];
    let bad = circles(&three);
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(
        bad[0].starts_with("src/gpu: fragment -> record -> targets -> fragment"),
        "{bad:?}"
    );
    let ok = [
        file("gpu/mod.rs", "mod record;\nuse record::HIT_T;\n"),
        file(
            "gpu/record.rs",
            "use super::GpuOptions;\nuse crate::gpu::mod_item;\n",
        ),
        file("gpu/fragment/mod.rs", "mod ring;\nuse ring::Ring;\n"),
        file(
            "gpu/fragment/ring.rs",
            "use super::Cast;\nuse super::super::record::HIT_T;\n",
        ),
        file(
            "gpu/x.rs",
            "fn f() {}\n#[cfg(test)]\nmod tests {\n    use super::super::record;\n}\n",
        ),
        file("gpu/record2.rs", "use crate::gpu::x::f;\n"),
    ];
    assert!(circles(&ok).is_empty(), "{:?}", circles(&ok));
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
