//! The architecture test: the allowed `use crate::…` edges between the
//! top-level modules of the library are written once, in the README's "How
//! it is built" (between the `architecture:begin` / `architecture:end`
//! markers), and this test holds `src/` and `sim/` to that picture. It also
//! checks that only the modules the README names spawn tokio tasks. Test
//! modules (`#[cfg(test)]`) are not the library's shape and are skipped.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The README's picture: module → the modules it may import, and the
/// modules allowed to spawn tasks.
struct Picture {
    allowed: BTreeMap<String, BTreeSet<String>>,
    spawners: BTreeSet<String>,
}

fn ticked(cell: &str) -> BTreeSet<String> {
    cell.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

fn picture() -> Picture {
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let start = readme
        .find("<!-- architecture:begin -->")
        .expect("README: architecture:begin marker");
    let end = readme
        .find("<!-- architecture:end -->")
        .expect("README: architecture:end marker");
    let mut allowed = BTreeMap::new();
    let mut spawners = BTreeSet::new();
    for line in readme[start..end].lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // | `module` | `a`, `b` | yes/no |
        if cells.len() < 5 || !cells[1].starts_with('`') {
            continue;
        }
        let module = ticked(cells[1]).into_iter().next().unwrap();
        allowed.insert(module.clone(), ticked(cells[2]));
        if cells[3].eq_ignore_ascii_case("yes") {
            spawners.insert(module);
        }
    }
    assert!(
        allowed.len() >= 9,
        "README picture has {} rows",
        allowed.len()
    );
    Picture { allowed, spawners }
}

/// The top-level module a source file belongs to.
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(ROOT).unwrap();
    let mut parts = rel.iter().map(|p| p.to_string_lossy().to_string());
    match parts.next().as_deref() {
        Some("sim") => "sim".into(),
        _ => {
            let first = parts.next().unwrap();
            first.trim_end_matches(".rs").to_string()
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file without its `#[cfg(test)]` items (a test module to its end).
fn library_part(text: &str) -> String {
    let mut out = String::new();
    let mut skip_depth: Option<i64> = None;
    let mut depth = 0i64;
    let mut pending_cfg_test = false;
    for line in text.lines() {
        let t = line.trim();
        if skip_depth.is_none() && t == "#[cfg(test)]" {
            pending_cfg_test = true;
            continue;
        }
        let opens = line.matches('{').count() as i64;
        let closes = line.matches('}').count() as i64;
        if pending_cfg_test {
            pending_cfg_test = false;
            if opens > closes {
                skip_depth = Some(depth);
                depth += opens - closes;
                continue;
            }
            // A one-line test item.
            continue;
        }
        depth += opens - closes;
        if let Some(d) = skip_depth {
            if depth <= d {
                skip_depth = None;
            }
            continue;
        }
        // Comments are not code.
        if t.starts_with("//") {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// Every `crate::X` a file names, and whether it spawns a task.
fn edges(code: &str) -> (BTreeSet<String>, bool) {
    let mut used = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + 7..];
        let name: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        // `reckon::crate::` cannot occur; `$crate::` in macros is not an edge.
        let preceded_by_dollar = i > 0 && rest.as_bytes()[i - 1] == b'$';
        if !name.is_empty() && !preceded_by_dollar {
            used.insert(name);
        }
        rest = after;
    }
    // `use crate::{a, b}` groups.
    let mut rest = code;
    while let Some(i) = rest.find("crate::{") {
        let after = &rest[i + 8..];
        let group = &after[..after.find('}').unwrap_or(after.len())];
        for item in group.split(',') {
            let name: String = item
                .trim()
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                used.insert(name);
            }
        }
        rest = after;
    }
    let spawns = ["tokio::spawn", "task::spawn", "spawn_blocking", "JoinSet"]
        .iter()
        .any(|s| code.contains(s));
    (used, spawns)
}

#[test]
fn imports_follow_the_readme_picture() {
    let pic = picture();
    let mut files = Vec::new();
    rust_files(&Path::new(ROOT).join("src"), &mut files);
    rust_files(&Path::new(ROOT).join("sim"), &mut files);
    let mut wrong = Vec::new();
    let mut seen_modules = BTreeSet::new();
    for f in &files {
        let m = module_of(f);
        if m == "lib" || m == "main" {
            continue;
        }
        seen_modules.insert(m.clone());
        let Some(ok) = pic.allowed.get(&m) else {
            wrong.push(format!(
                "{}: module `{m}` is not in the README picture",
                f.display()
            ));
            continue;
        };
        let code = library_part(&std::fs::read_to_string(f).unwrap());
        let (used, spawns) = edges(&code);
        for u in used {
            if u != m && !ok.contains(&u) {
                wrong.push(format!("{}: `{m}` imports `{u}`", f.display()));
            }
        }
        if spawns && !pic.spawners.contains(&m) {
            wrong.push(format!("{}: `{m}` spawns a task", f.display()));
        }
    }
    assert!(wrong.is_empty(), "forbidden edges:\n{}", wrong.join("\n"));
    for m in pic.allowed.keys() {
        assert!(
            seen_modules.contains(m),
            "README names `{m}`, src/ has no such module"
        );
    }
}

#[test]
fn the_checker_sees_edges_spawns_and_skips_test_modules() {
    let code = "use crate::geo::x;\nuse crate::{nav, sample::Y};\nfn f() { crate::link::g(); tokio::spawn(async {}); }\n#[cfg(test)]\nmod tests {\n    use crate::app::X;\n}\n";
    let lib = library_part(code);
    assert!(!lib.contains("crate::app"), "{lib}");
    let (used, spawns) = edges(&lib);
    assert_eq!(
        used,
        ["geo", "link", "nav", "sample"].map(String::from).into()
    );
    assert!(spawns);
    let (_, none) = edges("// tokio::spawn in a comment is code here\nfn f() {}");
    assert!(
        none,
        "edges() itself does not strip comments; library_part does"
    );
    let (_, no) = edges(&library_part("// tokio::spawn\nfn f() {}"));
    assert!(!no);
}
