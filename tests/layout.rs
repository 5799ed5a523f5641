//! The layout the module docs promise, checked on the source itself: no circle of imports
//! between the files of one module, nothing below the server importing it, and the search
//! not reaching up into the session that drives it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Every `.rs` file under `dir` with its code (comment lines left out: a doc link is not an
/// import).
fn sources(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                let code: String =
                    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
                out.insert(p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(), code);
            }
        }
    }
    out
}

/// The sibling files (not `mod.rs`) of each module folder, and which of them names which.
fn sibling_edges(src: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<(String, String)>> {
    let mut modules: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for path in src.keys() {
        if let Some((module, file)) = path.rsplit_once('/') {
            if file != "mod.rs" && !module.contains('/') {
                modules.entry(module.to_string()).or_default().push(file.trim_end_matches(".rs").to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    for (module, files) in &modules {
        let mut edges = BTreeSet::new();
        for a in files {
            let code = &src[&format!("{module}/{a}.rs")];
            for b in files {
                let named = [format!("super::{b}::"), format!("super::{b}}}"), format!("super::{b};")]
                    .into_iter()
                    .chain([format!("crate::{module}::{b}::"), format!("super::{{{b}")])
                    .any(|pat| code.contains(&pat));
                if a != b && named {
                    edges.insert((a.clone(), b.clone()));
                }
            }
        }
        out.insert(module.clone(), edges);
    }
    out
}

/// A circle in a directed graph, if there is one.
fn circle(edges: &BTreeSet<(String, String)>) -> Option<Vec<String>> {
    let nodes: BTreeSet<&String> = edges.iter().flat_map(|(a, b)| [a, b]).collect();
    fn visit<'a>(
        n: &'a String,
        edges: &'a BTreeSet<(String, String)>,
        path: &mut Vec<&'a String>,
        done: &mut BTreeSet<&'a String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| *p == n) {
            return Some(path[i..].iter().map(|s| s.to_string()).chain([n.clone()]).collect());
        }
        if done.contains(n) {
            return None;
        }
        path.push(n);
        for (_, b) in edges.iter().filter(|(a, _)| a == n) {
            if let Some(c) = visit(b, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n);
        None
    }
    let mut done = BTreeSet::new();
    nodes.into_iter().find_map(|n| visit(n, edges, &mut Vec::new(), &mut done))
}

#[test]
fn no_circles_between_the_files_of_a_module() {
    let src = sources(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/src")));
    let edges = sibling_edges(&src);
    assert!(edges.contains_key("synthesis") && edges.contains_key("experiment"), "the modules were found");
    for (module, e) in &edges {
        assert!(circle(e).is_none(), "src/{module}: the files import each other in a circle: {:?}", circle(e));
    }
}

#[test]
fn the_circle_finder_finds_a_planted_circle() {
    let e: BTreeSet<(String, String)> =
        [("graph", "variety"), ("variety", "rules"), ("rules", "graph"), ("solve", "graph")]
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
    assert_eq!(circle(&e).map(|c| c.len()), Some(4), "{:?}", circle(&e));
    let src: BTreeMap<String, String> = [
        ("m/a.rs".to_string(), "use super::b::X;".to_string()),
        ("m/b.rs".to_string(), "fn f() { super::a::g() }".to_string()),
    ]
    .into();
    assert!(circle(&sibling_edges(&src)["m"]).is_some());
}

#[test]
fn nothing_below_the_server_imports_it_and_the_search_does_not_reach_up_into_the_session() {
    let src = sources(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/src")));
    for (path, code) in &src {
        let top = path.split('/').next().unwrap();
        if !matches!(top, "serve" | "cli" | "lib.rs" | "main.rs") {
            assert!(!code.contains("crate::serve"), "src/{path} imports the server");
        }
        if !matches!(top, "session" | "serve" | "cli" | "experiment" | "report" | "lib.rs" | "main.rs") {
            assert!(!code.contains("crate::session"), "src/{path} reaches up into the session module");
        }
    }
}
