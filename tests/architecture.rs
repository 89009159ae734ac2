//! The crate's layering, read from its source: every module imports only from modules below it
//! in the order of `LAYERS` (the order of `src/lib.rs`), and the files inside one module import
//! each other without loops. A reference is any `use` path or inline path starting with
//! `crate::`, `super::` or `self::` outside comments and string literals.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The top-level modules, lowest layer first.
const LAYERS: &[&str] = &[
    "core",
    "frame",
    "camera",
    "io",
    "weights",
    "backend",
    "segmentation",
    "workspace",
    "nn",
    "models",
    "grasp",
    "pipeline",
    "output",
    "eval",
    "overlay",
    "cli",
];

/// A source file's module path (`["backend", "cpu", "gemm"]`; the crate root is `[]`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let last = parts.pop().expect("a file name");
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_string());
    }
    parts
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("readable src") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a file without comments, string and char literals (replaced by spaces).
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == '*' && b[i + 1] == '/') {
                i += 1;
            }
            i += 2;
        } else if c == '"' {
            i += 1;
            while i < b.len() && b[i] != '"' {
                i += if b[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
            out.push(' ');
        } else if c == 'r' && next == Some('"')
            || c == 'r'
                && next == Some('#')
                && !b.get(i.wrapping_sub(1)).is_some_and(|p| p.is_alphanumeric() || *p == '_')
        {
            // Raw strings: r"..." and r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            while j < b.len() && !(b[j] == '"' && (0..hashes).all(|h| b.get(j + 1 + h) == Some(&'#'))) {
                j += 1;
            }
            i = j + 1 + hashes;
            out.push(' ');
        } else if c == '\'' && next.is_some() && b.get(i + 2) == Some(&'\'') {
            i += 3;
            out.push(' ');
        } else if c == '\'' && next == Some('\\') {
            i += 2;
            while i < b.len() && b[i] != '\'' {
                i += 1;
            }
            i += 1;
            out.push(' ');
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// Expands one `use` tree (`a::{b, c::{d, e}}`) into its paths.
fn expand(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else { return vec![tree.split(" as ").next().unwrap_or("").trim().to_string()] };
    let prefix = tree[..open].trim_end_matches("::").trim();
    let inner = &tree[open + 1..tree.rfind('}').expect("balanced braces")];
    let (mut parts, mut depth, mut start) = (Vec::new(), 0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.trim().is_empty())
        .flat_map(expand)
        .map(|p| if p == "self" { prefix.to_string() } else { format!("{prefix}::{p}") })
        .collect()
}

/// The inline modules (`mod name { ... }`) of `code`, each with its name and body, and the code
/// with their bodies blanked out.
fn inline_modules(code: &str) -> (String, Vec<(String, String)>) {
    let mut outer = code.to_string();
    let mut found = Vec::new();
    let mut from = 0;
    while let Some(i) = outer[from..].find("mod ") {
        let at = from + i;
        from = at + 4;
        if outer[..at].chars().last().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let after = &outer[at + 4..];
        let name: String = after.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let rest = after[name.len()..].trim_start();
        if name.is_empty() || !rest.starts_with('{') {
            continue;
        }
        let open = at + 4 + name.len() + (after.len() - name.len() - rest.len());
        let mut depth = 0;
        let mut close = open;
        for (k, c) in outer[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        close = open + k;
                        break;
                    }
                }
                _ => {}
            }
        }
        found.push((name, outer[open + 1..close].to_string()));
        outer.replace_range(open + 1..close, &" ".repeat(close - open - 1));
    }
    (outer, found)
}

/// The modules the code of module `current` refers to, its inline modules' references included.
fn referenced_modules(code: &str, current: &[String], modules: &BTreeSet<Vec<String>>) -> Vec<Vec<String>> {
    let (outer, inner) = inline_modules(code);
    let mut out: Vec<Vec<String>> =
        referenced_paths(&outer).iter().filter_map(|p| resolve(p, current, modules)).collect();
    for (name, body) in inner {
        let mut sub = current.to_vec();
        sub.push(name);
        out.extend(referenced_modules(&body, &sub, modules));
    }
    out
}

/// Every path the code refers to: the expanded `use` trees and the inline `crate::` /
/// `super::` / `self::` paths.
fn referenced_paths(code: &str) -> Vec<String> {
    let mut paths = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find("use ") {
        let before_ok = at == 0 || !rest[..at].chars().last().is_some_and(|c| c.is_alphanumeric() || c == '_');
        let tail = &rest[at + 4..];
        let end = tail.find(';').unwrap_or(tail.len());
        if before_ok {
            paths.extend(expand(&tail[..end].split_whitespace().collect::<Vec<_>>().join(" ")));
        }
        rest = &tail[if before_ok { end } else { 0 }..];
    }
    for root in ["crate::", "super::", "self::"] {
        let mut from = 0;
        while let Some(i) = code[from..].find(root) {
            let at = from + i;
            from = at + root.len();
            if code[..at].chars().last().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let end = code[at..]
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .map_or(code.len(), |e| at + e);
            paths.push(code[at..end].trim_end_matches(':').to_string());
        }
    }
    paths
}

/// The module a path refers to (the longest module prefix of its absolute form), if inside the
/// crate.
fn resolve(path: &str, current: &[String], modules: &BTreeSet<Vec<String>>) -> Option<Vec<String>> {
    let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let (mut abs, rest): (Vec<String>, &[&str]) = match segs.first() {
        Some(&"crate") => (Vec::new(), &segs[1..]),
        Some(&"super") | Some(&"self") => {
            // `self` is the file's module; `super` its parent (a non-mod file's module is its own).
            let mut base = current.to_vec();
            let mut i = 0;
            while i < segs.len() && matches!(segs[i], "super" | "self") {
                if segs[i] == "super" {
                    base.pop();
                }
                i += 1;
            }
            (base, &segs[i..])
        }
        _ => return None,
    };
    let mut best = abs.clone();
    for s in rest {
        abs.push(s.to_string());
        if modules.contains(&abs) {
            best = abs.clone();
        } else {
            break;
        }
    }
    Some(best)
}

struct Graph {
    /// file module -> modules it refers to.
    edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
}

/// The crate's own import graph.
fn graph() -> Graph {
    graph_of(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"))
}

/// The import graph of the crate whose sources lie under `src`.
fn graph_of(src: &Path) -> Graph {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(src, f)).collect();
    let mut edges = BTreeMap::new();
    for f in &files {
        let m = module_of(src, f);
        let code = code_only(&std::fs::read_to_string(f).expect("readable"));
        let targets: BTreeSet<Vec<String>> = referenced_modules(&code, &m, &modules)
            .into_iter()
            // A module's references to its own submodules (and to itself) are not imports.
            .filter(|t| !t.starts_with(&m) && !t.is_empty())
            .collect();
        edges.insert(m, targets);
    }
    Graph { edges }
}

fn rank(top: &str) -> usize {
    LAYERS
        .iter()
        .position(|l| *l == top)
        .unwrap_or_else(|| panic!("top-level module {top} is not in LAYERS (tests/architecture.rs)"))
}

/// The imports of `g` that reach up the layers, as `from -> to`.
fn upward_imports(g: &Graph) -> Vec<String> {
    let mut upward = Vec::new();
    for (from, targets) in &g.edges {
        let Some(top) = from.first() else { continue };
        for t in targets {
            if t[0] != *top && rank(&t[0]) > rank(top) {
                upward.push(format!("{} -> {}", from.join("::"), t.join("::")));
            }
        }
    }
    upward
}

/// An import loop among the file modules of `g` (depth-first search), as the modules along it.
fn import_loop(g: &Graph) -> Option<Vec<String>> {
    fn visit(
        v: &Vec<String>,
        g: &Graph,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<String>> {
        state.insert(v.clone(), 1);
        stack.push(v.clone());
        for w in g.edges.get(v).into_iter().flatten().filter(|w| g.edges.contains_key(*w)) {
            match state.get(w) {
                Some(1) => {
                    let at = stack.iter().position(|s| s == w).expect("on the stack");
                    return Some(stack[at..].iter().chain([w]).map(|m| m.join("::")).collect());
                }
                None => {
                    if let Some(c) = visit(w, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.edges.keys() {
        if !state.contains_key(v) {
            if let Some(cycle) = visit(v, g, &mut state, &mut Vec::new()) {
                return Some(cycle);
            }
        }
    }
    None
}

#[test]
fn every_module_imports_only_from_lower_layers() {
    let g = graph();
    let upward = upward_imports(&g);
    println!("{} modules, {} imports between them", g.edges.len(), g.edges.values().map(|t| t.len()).sum::<usize>());
    assert!(upward.is_empty(), "imports reaching up the layers:\n{}", upward.join("\n"));
}

#[test]
fn the_files_of_a_module_import_each_other_without_loops() {
    if let Some(cycle) = import_loop(&graph()) {
        panic!("an import loop: {}", cycle.join(" -> "));
    }
}

/// The two checks catch what they are for: a crate written to a temporary folder with one
/// upward import (`core` reaching `cli`) and one loop (`cli::a` and `cli::b` importing each
/// other), and the same crate with both taken out, which passes.
#[test]
fn a_planted_loop_and_a_planted_upward_import_are_caught() {
    let src = std::env::temp_dir().join(format!("ssgd-architecture-{}", std::process::id())).join("src");
    let _ = std::fs::remove_dir_all(&src);
    for dir in ["core", "cli"] {
        std::fs::create_dir_all(src.join(dir)).unwrap();
    }
    let write = |files: &[(&str, &str)]| {
        for (name, text) in files {
            std::fs::write(src.join(name), text).unwrap();
        }
    };
    write(&[
        ("lib.rs", "pub mod core;\npub mod cli;\n"),
        ("core/mod.rs", "pub mod tensor;\nuse crate::cli::a::Thing;\n"),
        ("core/tensor.rs", "pub struct Tensor;\n"),
        ("cli/mod.rs", "pub mod a;\npub mod b;\nuse crate::core::tensor::Tensor;\n"),
        ("cli/a.rs", "use super::b::Other;\npub struct Thing;\n"),
        ("cli/b.rs", "pub struct Other;\nfn f() -> super::a::Thing { super::a::Thing }\n"),
    ]);
    let g = graph_of(&src);
    assert_eq!(upward_imports(&g), ["core -> cli::a"], "the planted upward import");
    let cycle = import_loop(&g).expect("the planted loop");
    assert!(cycle.contains(&"cli::a".to_string()) && cycle.contains(&"cli::b".to_string()), "{cycle:?}");
    write(&[("core/mod.rs", "pub mod tensor;\n"), ("cli/b.rs", "pub struct Other;\n")]);
    let g = graph_of(&src);
    assert!(upward_imports(&g).is_empty() && import_loop(&g).is_none(), "and without them, none");
}

/// The checker sees what it must: upward imports and loops in small hand-written sources.
#[test]
fn the_checker_finds_use_trees_and_inline_paths() {
    let code = code_only("use crate::a::{b, c::{d, e as f}};\n// use crate::z;\nfn g() { let s = \"crate::y\"; crate::h::i(); super::j::k(); }");
    let mut paths = referenced_paths(&code);
    paths.sort();
    assert_eq!(paths, ["crate::a", "crate::a::b", "crate::a::c::d", "crate::a::c::e", "crate::h::i", "super::j::k"]);
    let modules: BTreeSet<Vec<String>> =
        [vec!["a".to_string()], vec!["a".into(), "c".into()], vec!["j".into()]].into_iter().collect();
    assert_eq!(resolve("crate::a::c::d", &[], &modules), Some(vec!["a".to_string(), "c".into()]));
    assert_eq!(resolve("super::j::k", &["x".to_string()], &modules), Some(vec!["j".to_string()]));
    // `super` inside an inline module is the file's own module.
    let inline = code_only("mod tests { use super::*; fn t() { crate::j::k(); } }");
    let found: BTreeSet<Vec<String>> = referenced_modules(&inline, &["a".to_string()], &modules).into_iter().collect();
    assert_eq!(found, [vec!["a".to_string()], vec!["j".to_string()]].into_iter().collect());
}
