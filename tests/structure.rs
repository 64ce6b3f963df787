//! The layout's rules, checked on the source: no module imports another in a cycle, no
//! `too_many_arguments` allowance, and backend names spelled once (`settings::Hardware`).
//! And the documents': the README stays short, every relative link in it and in docs/
//! resolves, and every scene docs/BENCHMARKS.md names is in the repository.
//!
//! The import graph is between files: an edge for every `crate::…` or `super::…` path in a
//! file's non-test code, to the file of the longest module prefix of that path. Re-exports a
//! folder's `mod.rs` makes of its own children (`pub use child::…`) are the folder's interface,
//! not imports, and are not edges.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `a::b` for src/a/b.rs and src/a/b/mod.rs; "" for lib.rs and main.rs.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib" || l == "main") {
        parts.pop();
    }
    parts.join("::")
}

/// The code before the file's unit tests.
fn non_test_code(text: &str) -> &str {
    text.find("#[cfg(test)]").map_or(text, |i| &text[..i])
}

/// Every `crate::x::y` or `super::x` path, as module segments (stopping at braces and items).
fn paths(code: &str) -> Vec<(bool, Vec<String>)> {
    let mut out = Vec::new();
    for (prefix, is_super) in [("crate::", false), ("super::", true)] {
        let mut rest = code;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let segs: Vec<String> = rest
                .split("::")
                .map(|s| {
                    s.chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect::<String>()
                })
                .take_while(|s| !s.is_empty())
                .collect();
            out.push((is_super, segs));
        }
    }
    out
}

fn import_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let modules: BTreeMap<String, PathBuf> = files.iter().map(|f| (module_of(&src, f), f.clone())).collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, file) in &modules {
        let text = std::fs::read_to_string(file).unwrap();
        // `super` of a::b (a/b.rs) is a; of a folder's mod.rs (module a), the crate root.
        let mut parent: Vec<String> = module.split("::").filter(|s| !s.is_empty()).map(String::from).collect();
        parent.pop();
        for (is_super, segs) in paths(non_test_code(&text)) {
            let mut full = if is_super { parent.clone() } else { Vec::new() };
            full.extend(segs);
            // The longest prefix that names a module file.
            let target = (1..=full.len())
                .rev()
                .map(|n| full[..n].join("::"))
                .find(|m| modules.contains_key(m));
            if let Some(t) = target
                && t != *module
                && !module.starts_with(&format!("{t}::"))
                && !t.is_empty()
            {
                graph.entry(module.clone()).or_default().insert(t);
            }
        }
        graph.entry(module.clone()).or_default();
    }
    graph
}

/// A cycle in `graph`, if there is one.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in graph.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|s| s == m).unwrap();
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(m, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_module_imports_another_in_a_cycle() {
    let graph = import_graph();
    // The graph is read at all: the bake imports its passes.
    assert!(
        graph["bake"].contains("direct") && graph["bake"].contains("backend"),
        "{graph:?}"
    );
    assert_eq!(find_cycle(&graph), None);
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    g.entry("c".into()).or_default().insert("a".into());
    assert_eq!(find_cycle(&g).map(|c| c.len()), Some(4));
    g.get_mut("c").unwrap().clear();
    assert_eq!(find_cycle(&g), None);
}

#[test]
fn no_too_many_arguments_allowance_and_one_spelling_of_the_backends() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(!text.contains("too_many_arguments"), "{}", f.display());
        if f.ends_with("settings.rs") {
            continue;
        }
        for literal in ["\"gpu\"", "\"cpu\""] {
            assert!(
                !non_test_code(&text).contains(literal),
                "{} spells a backend as {literal}; use settings::Hardware",
                f.display()
            );
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every Markdown file under docs/.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            docs.push(p);
        }
    }
    docs.sort();
    docs
}

/// The targets of a Markdown text's inline links and images, `[text](target)`, outside code.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Inline code spans are not links.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            if let Some(end) = rest.find(')') {
                out.push(rest[..end].trim().to_string());
                rest = &rest[end..];
            }
        }
    }
    out
}

/// `#heading` anchors as GitHub makes them: lower case, spaces to hyphens, punctuation dropped.
fn anchors(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter(|l| l.starts_with('#'))
        .map(|l| {
            l.trim_start_matches('#')
                .trim()
                .to_lowercase()
                .chars()
                .filter_map(|c| match c {
                    ' ' => Some('-'),
                    c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
                    _ => None,
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_readme_stays_short() {
    let lines = std::fs::read_to_string(root().join("README.md"))
        .unwrap()
        .lines()
        .count();
    assert!(lines < 400, "README.md has {lines} lines; guides belong in docs/");
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let mut checked = 0;
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        for target in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let file = if path.is_empty() {
                doc.clone()
            } else {
                doc.parent().unwrap().join(path)
            };
            assert!(file.exists(), "{}: the link {target} names no file", doc.display());
            if !anchor.is_empty() {
                let linked = std::fs::read_to_string(&file).unwrap();
                assert!(
                    anchors(&linked).contains(anchor),
                    "{}: the link {target} names no heading of {}",
                    doc.display(),
                    file.display()
                );
            }
            checked += 1;
        }
    }
    // The check reads links at all: the README links to docs/.
    assert!(checked >= 10, "only {checked} links found");
}

#[test]
fn the_link_checker_finds_a_broken_link() {
    let text = "see [a](docs/NOPE.md) and `[not](a link)`\n```\n[nor](this)\n```\n[b](#x)";
    assert_eq!(link_targets(text), ["docs/NOPE.md", "#x"]);
    assert!(anchors("## Memory, errors and atomic output").contains("memory-errors-and-atomic-output"));
}

#[test]
fn every_scene_the_benchmarks_name_is_in_the_repository() {
    let text = std::fs::read_to_string(root().join("docs/BENCHMARKS.md")).unwrap();
    let mut named = BTreeSet::new();
    let mut rest = text.as_str();
    while let Some(i) = rest.find("scenes/") {
        rest = &rest[i..];
        let path: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || "/_.-".contains(*c))
            .collect();
        rest = &rest[path.len()..];
        let path = path.trim_end_matches('.');
        if path.ends_with(".glb") || path.ends_with(".gltf") {
            named.insert(path.to_string());
        }
    }
    assert!(named.len() >= 4, "{named:?}");
    for path in named {
        assert!(
            root().join(&path).is_file(),
            "docs/BENCHMARKS.md names {path}, which is not in the repository"
        );
    }
}
