//! The layering ARCHITECTURE.md promises, read from the source: every top
//! module imports only what the document's layering table allows (the
//! table is read from ARCHITECTURE.md itself, so the document and the code
//! cannot drift apart), the modules inside `src/sim`, `src/hw`, `src/app`
//! and `src/discrepancy` import each other without a cycle, the leaves of
//! `src/sim` (plain data and numerical kernels) import none of the others,
//! the model imports nothing of what runs on it, `src/sim` uses no UI,
//! GPU or rerun crate, and no function returns `Result<_, String>`.
//!
//! The check reads every path in the non-test code of a file (`use` lines
//! and paths in expressions alike): `super::NAME` and `crate::sim::NAME`
//! inside `src/sim`, and `crate::NAME` anywhere. Names that `sim/mod.rs`
//! re-exports are traced to the module that defines them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn source(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Unit tests may import anything: only the code above them counts.
    let code = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => &text[..],
    };
    // Comments (doc links name other modules without importing them).
    code.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every identifier that follows `prefix` in `code`, with the rest of the
/// path (up to a character that cannot be in a path), e.g. for `super::`:
/// `model::{Inputs, Model}` gives "model" and the group's names.
fn paths_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find(prefix) {
        let start = from + i;
        let before = code[..start].chars().last();
        from = start + prefix.len();
        // `super::super::` or `a::super::` are not what we look for.
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let rest = &code[from..];
        let end = rest
            .find(|c: char| {
                !(c.is_alphanumeric()
                    || c == '_'
                    || c == ':'
                    || c == '{'
                    || c == '}'
                    || c == ','
                    || c == ' '
                    || c == '\n'
                    || c == '*')
            })
            .unwrap_or(rest.len());
        // A `{` group runs to its matching `}`.
        let path = &rest[..end];
        let path = match (path.find('{'), path.find('}')) {
            (Some(_), Some(close)) => &path[..=close],
            (Some(open), None) => &path[..open],
            _ => path.split([' ', '\n', ',', '}']).next().unwrap_or(""),
        };
        out.push(path);
    }
    out
}

/// The first segment of a path, and for a `{..}` group right after the
/// prefix, each member's first segment.
fn heads(path: &str) -> Vec<String> {
    let path = path.trim();
    if let Some(inner) = path.strip_prefix('{') {
        let inner = inner.trim_end_matches('}');
        return inner
            .split(',')
            .map(|p| p.trim().split("::").next().unwrap_or("").trim().to_string())
            .filter(|s| !s.is_empty())
            .collect();
    }
    vec![path.split("::").next().unwrap_or("").trim().to_string()]
}

fn sim_modules(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            let stem = p.file_stem()?.to_str()?.to_string();
            (p.extension()? == "rs" && stem != "mod").then_some(stem)
        })
        .collect()
}

/// Names `sim/mod.rs` re-exports, with the module that defines each.
fn reexports(mod_rs: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for p in paths_after(mod_rs, "pub use ") {
        let p = p.trim();
        let Some((module, names)) = p.split_once("::") else {
            continue;
        };
        let names = names.trim().trim_start_matches('{').trim_end_matches('}');
        for n in names.split(',') {
            let n = n.trim();
            if !n.is_empty() {
                out.insert(n.to_string(), module.trim().to_string());
            }
        }
    }
    out
}

fn sim_graph() -> BTreeMap<String, BTreeSet<String>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/sim");
    let modules = sim_modules(&dir);
    let exported = reexports(&source(&dir.join("mod.rs")));
    let resolve = |name: &str| -> Option<String> {
        if modules.contains(name) {
            Some(name.to_string())
        } else {
            exported.get(name).cloned()
        }
    };
    let mut graph = BTreeMap::new();
    for m in &modules {
        let code = source(&dir.join(format!("{m}.rs")));
        let mut deps = BTreeSet::new();
        for prefix in ["super::", "crate::sim::"] {
            for p in paths_after(&code, prefix) {
                for h in heads(p) {
                    if let Some(d) = resolve(&h)
                        && &d != m
                    {
                        deps.insert(d);
                    }
                }
            }
        }
        graph.insert(m.clone(), deps);
    }
    graph
}

/// A cycle of the graph, if any (depth-first search).
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for d in graph.get(n).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let i = stack.iter().position(|s| s == d).unwrap_or(0);
                    let mut c = stack[i..].to_vec();
                    c.push(d.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(d, graph, state, stack) {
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
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(c) = visit(n, graph, &mut state, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn the_cycle_finder_finds_cycles() {
    let g = |edges: &[(&str, &str)]| {
        let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            m.entry(a.to_string()).or_default().insert(b.to_string());
            m.entry(b.to_string()).or_default();
        }
        m
    };
    assert_eq!(find_cycle(&g(&[("a", "b"), ("b", "c")])), None);
    let c = find_cycle(&g(&[("a", "b"), ("b", "c"), ("c", "a")])).expect("a cycle");
    assert_eq!(c.first(), c.last());
    assert_eq!(c.len(), 4);
    // The path reader sees groups, nested paths and expression paths.
    let code = "use super::model::{A, B};\nuse super::{kinematics, math::Dual};\nlet x = super::paper::f();";
    let mut hs: Vec<String> = paths_after(code, "super::")
        .into_iter()
        .flat_map(heads)
        .collect();
    hs.sort();
    assert_eq!(hs, ["kinematics", "math", "model", "paper"]);
}

#[test]
fn sim_modules_form_layers_without_a_cycle() {
    let graph = sim_graph();
    assert!(graph.len() >= 8, "read the modules of src/sim: {graph:?}");
    if let Some(c) = find_cycle(&graph) {
        panic!(
            "src/sim has an import cycle: {}\nthe whole graph: {graph:#?}",
            c.join(" -> ")
        );
    }
}

/// The leaves of `src/sim`: the plain data of a step and the numerical
/// kernels (dual numbers, GMRES, the Newton and least-squares solvers),
/// which every module above may use.
const SIM_LEAVES: [&str; 4] = ["state", "math", "krylov", "solve"];

#[test]
fn sim_leaves_import_nothing_of_sim() {
    let graph = sim_graph();
    for leaf in SIM_LEAVES {
        let deps = graph
            .get(leaf)
            .unwrap_or_else(|| panic!("src/sim/{leaf}.rs is missing"));
        assert!(deps.is_empty(), "src/sim/{leaf}.rs imports {deps:?}");
    }
}

/// The modules that run on a compiled model: each imports `model`, and
/// `model` (compilation, accessors, workspace) imports none of them.
const ON_THE_MODEL: [&str; 7] = [
    "step", "statics", "observe", "inverse", "run", "runner", "scenario",
];

#[test]
fn the_model_imports_nothing_that_runs_on_it() {
    let graph = sim_graph();
    let model = &graph["model"];
    for m in ON_THE_MODEL {
        assert!(
            graph.get(m).is_some_and(|d| d.contains("model")),
            "src/sim/{m}.rs is missing or does not run on the model"
        );
        assert!(
            !model.contains(m),
            "src/sim/model.rs imports {m}, which runs on the model"
        );
    }
}

/// `crate::NAME` paths of every file under `src/<dir>`, as (file, NAME).
fn crate_refs(dir: &str) -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = Vec::new();
    let files = if root.join(dir).is_dir() {
        rust_files(&root.join(dir))
    } else {
        vec![root.join(format!("{dir}.rs"))]
    };
    for p in files {
        let code = source(&p);
        for path in paths_after(&code, "crate::") {
            for h in heads(path) {
                out.push((p.display().to_string(), h));
            }
        }
    }
    out
}

/// Every `.rs` file under `dir`, recursively, sorted.
fn rust_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The layering table of ARCHITECTURE.md: each top module with the modules
/// it may import (`None`: every module).
fn layering_table() -> BTreeMap<String, Option<BTreeSet<String>>> {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("ARCHITECTURE.md"))
            .expect("ARCHITECTURE.md");
    let start = doc
        .find("| module | may import |")
        .expect("ARCHITECTURE.md has the layering table (| module | may import |)");
    let names = |cell: &str| -> BTreeSet<String> {
        cell.split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect()
    };
    let mut out = BTreeMap::new();
    for line in doc[start..].lines().skip(2) {
        let line = line.trim();
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 2, "a layering row has two cells: {line}");
        let allowed = match cells[1] {
            "every module" => None,
            "nothing of the crate" => Some(BTreeSet::new()),
            c => Some(names(c)),
        };
        for m in names(cells[0]) {
            out.insert(m, allowed.clone());
        }
    }
    out
}

/// The crate's top modules, from `src/lib.rs`.
fn top_modules() -> BTreeSet<String> {
    let lib = source(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"));
    lib.lines()
        .filter_map(|l| {
            let l = l.trim();
            let rest = l
                .strip_prefix("pub mod ")
                .or_else(|| l.strip_prefix("mod "))?;
            Some(rest.trim_end_matches(';').trim().to_string())
        })
        .collect()
}

#[test]
fn every_module_imports_only_what_the_architecture_table_allows() {
    let table = layering_table();
    let modules = top_modules();
    assert!(modules.len() >= 10, "read src/lib.rs: {modules:?}");
    for m in &modules {
        let allowed = table
            .get(m)
            .unwrap_or_else(|| panic!("src/{m} is not in ARCHITECTURE.md's layering table"));
        for t in table.keys() {
            assert!(
                modules.contains(t),
                "the layering table names `{t}`, which src/lib.rs does not have"
            );
        }
        let Some(allowed) = allowed else { continue };
        let bad: Vec<_> = crate_refs(m)
            .into_iter()
            .filter(|(_, h)| h != m && modules.contains(h) && !allowed.contains(h))
            .collect();
        assert!(
            bad.is_empty(),
            "src/{m} may import only {allowed:?} (ARCHITECTURE.md), but: {bad:?}"
        );
    }
}

#[test]
fn the_table_reader_sees_a_forbidden_import() {
    // The check above must be able to fail: `viz` may not import `app`,
    // and a path to it is found in code, not in comments.
    let table = layering_table();
    let viz = table["viz"].as_ref().expect("viz has a list");
    assert!(viz.contains("sim") && viz.contains("render") && !viz.contains("app"));
    assert_eq!(table["text"].as_ref().map(|s| s.len()), Some(0));
    assert_eq!(table["app"], None);
    let code = "// crate::app in a comment\nlet x = crate::app::ui::AppUi::new();";
    let found: Vec<String> = paths_after(&source_of(code), "crate::")
        .into_iter()
        .flat_map(heads)
        .collect();
    assert_eq!(found, ["app"]);
}

/// [`source`]'s treatment of a text (comments cut).
fn source_of(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The import graph of the modules inside `src/<dir>`: each file, and each
/// subfolder as one node (its files together). A file's `super::X` and a
/// subfolder file's `super::super::X`, and `crate::<dir>::X` anywhere, are
/// edges; names that `mod.rs` re-exports count as their defining module.
fn module_graph(dir: &str) -> BTreeMap<String, BTreeSet<String>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src").join(dir);
    let mut nodes: BTreeMap<String, Vec<(std::path::PathBuf, bool)>> = BTreeMap::new();
    for e in std::fs::read_dir(&root).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            for f in rust_files(&p) {
                nodes.entry(name.clone()).or_default().push((f, true));
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            if stem != "mod" {
                nodes.entry(stem).or_default().push((p, false));
            }
        }
    }
    let exported = reexports(&source(&root.join("mod.rs")));
    let resolve = |name: &str| -> Option<String> {
        if nodes.contains_key(name) {
            Some(name.to_string())
        } else {
            exported
                .get(name)
                .cloned()
                .filter(|m| nodes.contains_key(m))
        }
    };
    let inner = format!("crate::{dir}::");
    let mut graph = BTreeMap::new();
    for (node, files) in &nodes {
        let mut deps = BTreeSet::new();
        for (f, nested) in files {
            let code = source(f);
            let own = if *nested { "super::super::" } else { "super::" };
            for prefix in [own, inner.as_str()] {
                for p in paths_after(&code, prefix) {
                    for h in heads(p) {
                        if let Some(d) = resolve(&h)
                            && &d != node
                        {
                            deps.insert(d);
                        }
                    }
                }
            }
        }
        graph.insert(node.clone(), deps);
    }
    graph
}

#[test]
fn the_modules_of_hw_app_and_discrepancy_import_each_other_without_a_cycle() {
    for dir in ["hw", "app", "discrepancy", "discrepancy/workflow"] {
        let graph = module_graph(dir);
        assert!(graph.len() >= 5, "read the modules of src/{dir}: {graph:?}");
        if let Some(c) = find_cycle(&graph) {
            panic!(
                "src/{dir} has an import cycle: {}\nthe whole graph: {graph:#?}",
                c.join(" -> ")
            );
        }
    }
}

/// The leaf helpers at the bottom of the crate (number formatting, input
/// text, files, CSV, the latest-value slot): any layer may use them, and they import nothing.
const LEAVES: [&str; 4] = ["text", "files", "csvio", "slot"];

#[test]
fn leaf_helpers_import_nothing_of_the_crate() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    for leaf in LEAVES {
        let code = source(&root.join(format!("{leaf}.rs")));
        let refs: Vec<String> = paths_after(&code, "crate::")
            .into_iter()
            .flat_map(heads)
            .collect();
        assert!(refs.is_empty(), "src/{leaf}.rs imports {refs:?}");
    }
}

#[test]
fn sim_knows_nothing_of_render_app_hw_or_rerun() {
    let foreign: Vec<_> = crate_refs("sim")
        .into_iter()
        .filter(|(_, h)| ["render", "app", "hw", "rr", "viz", "discrepancy"].contains(&h.as_str()))
        .collect();
    assert!(
        foreign.is_empty(),
        "src/sim imports a layer above it: {foreign:?}"
    );
    let code: String = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/sim"))
        .unwrap()
        .map(|e| source(&e.unwrap().path()))
        .collect();
    for external in ["wgpu::", "winit::", "egui", "re_sdk", "re_chunk_store"] {
        assert!(!code.contains(external), "src/sim uses {external}");
    }
}

/// The `Result` types in `code` whose error type is `String`: each
/// `Result<`, its generic arguments read to the matching `>`, and the last
/// top-level argument compared with `String`.
fn string_error_results(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find("Result<") {
        let start = from + i + "Result<".len();
        let mut depth = 1;
        let mut end = start;
        for (j, c) in code[start..].char_indices() {
            match c {
                '<' => depth += 1,
                '>' => depth -= 1,
                _ => {}
            }
            if depth == 0 {
                end = start + j;
                break;
            }
        }
        let args = &code[start..end];
        let mut level = 0;
        let mut last = 0;
        for (j, c) in args.char_indices() {
            match c {
                '<' | '(' | '[' => level += 1,
                '>' | ')' | ']' => level -= 1,
                ',' if level == 0 => last = j + 1,
                _ => {}
            }
        }
        if last > 0 && args[last..].trim() == "String" {
            out.push(format!("Result<{args}>"));
        }
        from = end.max(start);
    }
    out
}

#[test]
fn the_string_error_reader_sees_one() {
    let code = "fn a() -> Result<Vec<(u8, String)>, String> {}\nfn b() -> io::Result<String> {}\nfn c() -> Result<String, Error> {}";
    assert_eq!(
        string_error_results(code),
        ["Result<Vec<(u8, String)>, String>"]
    );
}

/// ARCHITECTURE.md: "no library function returns `Result<_, String>`";
/// only the command-line edges (`src/main.rs`, `src/cli/`,
/// `discrepancy/cli.rs`) use `anyhow`, and none of them a `String` error.
#[test]
fn no_library_function_returns_a_string_error() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = Vec::new();
    for p in rust_files(&root) {
        for r in string_error_results(&source(&p)) {
            found.push(format!("{}: {r}", p.display()));
        }
    }
    assert!(found.is_empty(), "{found:#?}");
}
