//! The shape of the code and the docs, as a reader meets them: no circle among a library's
//! modules, every relative link in README.md and docs/ resolving (headings too), lines of at
//! most 100 characters, files of at most 600 lines and a README under 200 lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Every `.rs` file under `dir` (`target/` and `.git/` left out).
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if name != "target" && name != ".git" {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

/// The module path of a library source file: `sim/world/mod.rs` is `sim::world`.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    let last = parts.pop().expect("a file");
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

/// The paths a file imports with `use crate::...` and `use super::...` lines (braces expanded
/// one level deep, which is how the code writes them) or writes out in its code, as module paths
/// from the crate root.
fn imports(module: &[String], text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut statement = String::new();
    for line in text.lines() {
        let t = line.trim_start();
        if statement.is_empty()
            && !(t.starts_with("use ")
                || t.starts_with("pub use ")
                || t.starts_with("pub(crate) use "))
        {
            continue;
        }
        statement.push_str(t);
        if !t.contains(';') {
            continue;
        }
        let s = std::mem::take(&mut statement);
        let path = s.split_once("use ").map(|(_, p)| p.trim_end_matches(';').trim()).unwrap_or("");
        let base: Vec<String> = if path.starts_with("crate::") {
            vec![]
        } else if path.starts_with("super::") {
            module[..module.len().saturating_sub(1)].to_vec()
        } else {
            continue;
        };
        let rest = path.trim_start_matches("crate::").trim_start_matches("super::");
        let (prefix, group) = match rest.split_once('{') {
            Some((p, g)) => (p.trim_end_matches("::"), Some(g.trim_end_matches('}'))),
            None => (rest, None),
        };
        let mut head = base.clone();
        head.extend(prefix.split("::").filter(|p| !p.is_empty()).map(String::from));
        match group {
            Some(g) => {
                for item in g.split(',').map(str::trim).filter(|i| !i.is_empty()) {
                    let mut p = head.clone();
                    p.extend(
                        item.split("::").map(|x| x.split(' ').next().unwrap_or("").to_string()),
                    );
                    out.push(p);
                }
            }
            None => out.push(head),
        }
    }
    // paths written out in the code: `crate::sim::task::Task`, `super::transfer::Params`
    for line in text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//") && !l.trim_start().starts_with("use "))
    {
        for (root, base) in
            [("crate::", vec![]), ("super::", module[..module.len().saturating_sub(1)].to_vec())]
        {
            for (i, _) in line.match_indices(root) {
                if line[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == ':') {
                    continue;
                }
                let rest = &line[i + root.len()..];
                let end = rest
                    .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                    .unwrap_or(rest.len());
                let mut p = base.clone();
                p.extend(rest[..end].split("::").filter(|x| !x.is_empty()).map(String::from));
                out.push(p);
            }
        }
    }
    out
}

/// The circles among one library's modules, each as the list of modules around it.
fn circles(src: &Path) -> Vec<Vec<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.retain(|f| !f.strip_prefix(src).expect("under src").starts_with("bin"));
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(src, f)).collect();
    // a module importing what its parent re-exports is no circle: parents only gather
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for f in &files {
        let from = module_of(src, f);
        let text = std::fs::read_to_string(f).expect("readable");
        for path in imports(&from, &text) {
            // the deepest module the path names
            let Some(to) =
                (0..=path.len()).rev().map(|k| path[..k].to_vec()).find(|p| modules.contains(p))
            else {
                continue;
            };
            let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if common == from.len() || common == to.len() {
                continue;
            }
            edges.entry(from.clone()).or_default().insert(to);
        }
    }
    let mut found = Vec::new();
    for start in edges.keys() {
        // a path back to `start` through its siblings
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((at, trail)) = stack.pop() {
            for next in edges.get(&at).into_iter().flatten() {
                if next == start {
                    let names: Vec<String> = trail.iter().map(|m| m.join("::")).collect();
                    found.push(names);
                } else if seen.insert(next.clone()) {
                    let mut t = trail.clone();
                    t.push(next.clone());
                    stack.push((next.clone(), t));
                }
            }
        }
    }
    found
}

#[test]
fn no_library_has_a_circle_among_its_modules() {
    for lib in ["dme/src", "swarm-bench/src", "src", "python/src"] {
        let c = circles(&Path::new(ROOT).join(lib));
        assert!(c.is_empty(), "{lib}: modules that import each other: {c:?}");
    }
}

#[test]
fn the_circle_check_finds_a_circle() {
    let dir = std::env::temp_dir().join(format!("layout-circle-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("a")).unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod a;\n").unwrap();
    std::fs::write(dir.join("a/mod.rs"), "pub mod b;\npub mod c;\n").unwrap();
    std::fs::write(dir.join("a/b.rs"), "use crate::a::c::C;\npub struct B;\n").unwrap();
    std::fs::write(dir.join("a/c.rs"), "use super::{b::B, Other};\npub struct C;\n").unwrap();
    assert_eq!(circles(&dir).len(), 2, "b -> c and c -> b, found from each end");
    std::fs::write(dir.join("a/c.rs"), "use super::Other;\npub struct C;\n").unwrap();
    assert!(circles(&dir).is_empty());
    std::fs::remove_dir_all(dir).unwrap();
}

/// The relative link targets of a markdown file: `[text](target)` and `<img src="...">`.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(end) = rest.find(')') {
            out.push(rest[..end].to_string());
        }
    }
    for part in text.split("src=\"").skip(1) {
        if let Some(end) = part.find('"') {
            out.push(part[..end].to_string());
        }
    }
    out.retain(|l| !l.contains("://") && !l.starts_with("mailto:"));
    out
}

/// The anchors GitHub gives a page's headings: lower case, spaces as hyphens, everything but
/// letters, digits, hyphens and underscores dropped; a repeated heading gets `-1`, `-2`, ...
fn anchors(page: &str) -> Vec<String> {
    let (mut seen, mut bases): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    let mut in_code = false;
    for line in page.lines() {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
        }
        if in_code || !line.starts_with('#') {
            continue;
        }
        let title = line.trim_start_matches('#').trim();
        let slug: String = title
            .to_lowercase()
            .chars()
            .filter_map(|c| match c {
                ' ' => Some('-'),
                c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
                _ => None,
            })
            .collect();
        let n = bases.iter().filter(|b| **b == slug).count();
        seen.push(if n == 0 { slug.clone() } else { format!("{slug}-{n}") });
        bases.push(slug);
    }
    seen
}

#[test]
fn every_relative_link_of_the_docs_resolves() {
    let mut pages = vec![Path::new(ROOT).join("README.md")];
    for e in std::fs::read_dir(Path::new(ROOT).join("docs")).expect("docs/").flatten() {
        if e.path().extension().is_some_and(|x| x == "md") {
            pages.push(e.path());
        }
    }
    let mut broken = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).expect("readable");
        for link in links(&text) {
            let (target, anchor) = link.split_once('#').unwrap_or((link.as_str(), ""));
            let file = if target.is_empty() {
                page.clone()
            } else {
                page.parent().expect("in a folder").join(target)
            };
            let name = page.strip_prefix(ROOT).expect("in the workspace").display();
            if !file.exists() {
                broken.push(format!("{name}: {link}"));
            } else if !anchor.is_empty() && file.extension().is_some_and(|x| x == "md") {
                let headings = anchors(&std::fs::read_to_string(&file).expect("readable"));
                if !headings.iter().any(|h| h == anchor) {
                    broken.push(format!("{name}: {link} (no such heading)"));
                }
            }
        }
    }
    assert!(broken.is_empty(), "links to nothing:\n{}", broken.join("\n"));
}

#[test]
fn anchors_are_githubs() {
    let page = "# Push grid\n# Push: which poolings (the paper's first)\n```sh\n# not a \
        heading\n```\n## Push: which poolings (the paper's first)\n# Push\n";
    assert_eq!(
        anchors(page),
        [
            "push-grid",
            "push-which-poolings-the-papers-first",
            "push-which-poolings-the-papers-first-1",
            "push"
        ]
    );
}

/// Lines of at most rustfmt's default width and files short enough to read: a file that grows
/// past 600 lines becomes a folder of modules.
#[test]
fn no_rust_line_is_over_100_characters_and_no_file_over_600_lines() {
    const MAX_WIDTH: usize = 100;
    const MAX_LINES: usize = 600;
    let mut files = Vec::new();
    rust_files(Path::new(ROOT), &mut files);
    assert!(files.len() > 100, "found only {} .rs files", files.len());
    let mut wide = Vec::new();
    let mut long = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).expect("UTF-8 source");
        let name = file.strip_prefix(ROOT).expect("in the workspace").display().to_string();
        for (i, line) in text.lines().enumerate() {
            let width = line.chars().count();
            if width > MAX_WIDTH {
                wide.push(format!("{name}:{}: {width} characters", i + 1));
            }
        }
        let lines = text.lines().count();
        if lines > MAX_LINES {
            long.push(format!("{name}: {lines} lines"));
        }
    }
    assert!(wide.is_empty(), "lines over {MAX_WIDTH} characters:\n{}", wide.join("\n"));
    assert!(long.is_empty(), "files over {MAX_LINES} lines:\n{}", long.join("\n"));
}

/// What a newcomer reads first stays short; the reference is in docs/guide.md.
#[test]
fn the_readme_is_under_200_lines() {
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).expect("README.md");
    let lines = readme.lines().count();
    assert!(lines < 200, "README.md has {lines} lines");
}
