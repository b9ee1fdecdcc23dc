//! The architecture test: the allowed `use crate::…` edges between the
//! top-level modules of the library are written once, in the README's "How
//! it is built" (between the `architecture:begin` / `architecture:end`
//! markers), and this test holds `src/` and `sim/` to that picture. It also
//! checks that only the modules the README names spawn tokio tasks. Test
//! modules (`#[cfg(test)]`) are not the library's shape and are skipped.
//! It also holds two size rules: no function in `src/` over 80 lines and no
//! file in `src/` or `sim/` over 700 lines, unless the doc comment says why.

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

// ---------------------------------------------------------------------------
// Long functions: no function in `src/` over `MAX_FN_LINES` lines unless its
// doc comment says why (it must contain `LONG_REASON`).

/// Longest a function may be (from its `fn` line to its closing brace).
const MAX_FN_LINES: usize = 80;

/// What a long function's doc comment must say, followed by the reason.
const LONG_REASON: &str = "Long by design";

/// `text` with comments and the contents of string and char literals
/// replaced by spaces (newlines kept), so braces and `fn` in them are not
/// code. Lifetimes (`'a`) stay.
fn mask_non_code(text: &str) -> Vec<char> {
    let c: Vec<char> = text.chars().collect();
    let mut out = c.clone();
    let blank = |out: &mut Vec<char>, from: usize, to: usize| {
        for x in out.iter_mut().take(to.min(c.len())).skip(from) {
            if *x != '\n' {
                *x = ' ';
            }
        }
    };
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    let mut i = 0;
    while i < c.len() {
        let next = c.get(i + 1).copied();
        if c[i] == '/' && next == Some('/') {
            let end = c[i..]
                .iter()
                .position(|&x| x == '\n')
                .map_or(c.len(), |p| i + p);
            blank(&mut out, i, end);
            i = end;
        } else if c[i] == '/' && next == Some('*') {
            let (mut j, mut depth) = (i + 2, 1);
            while j < c.len() && depth > 0 {
                if c[j] == '/' && c.get(j + 1) == Some(&'*') {
                    depth += 1;
                    j += 2;
                } else if c[j] == '*' && c.get(j + 1) == Some(&'/') {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if c[i] == 'r'
            && (i == 0 || !ident(c[i - 1]) || (c[i - 1] == 'b' && (i < 2 || !ident(c[i - 2]))))
            && matches!(next, Some('"') | Some('#'))
        {
            // A raw string r"…", r#"…"#, br#"…"# (or an identifier starting with r#).
            let hashes = c[i + 1..].iter().take_while(|&&x| x == '#').count();
            if c.get(i + 1 + hashes) != Some(&'"') {
                i += 1;
                continue;
            }
            let body = i + 2 + hashes;
            let mut j = body;
            while j < c.len() {
                if c[j] == '"'
                    && c[j + 1..]
                        .iter()
                        .take(hashes)
                        .filter(|&&x| x == '#')
                        .count()
                        == hashes
                {
                    break;
                }
                j += 1;
            }
            blank(&mut out, body, j);
            i = j + 1 + hashes;
        } else if c[i] == '"' {
            let mut j = i + 1;
            while j < c.len() && c[j] != '"' {
                j += if c[j] == '\\' { 2 } else { 1 };
            }
            blank(&mut out, i + 1, j);
            i = j + 1;
        } else if c[i] == '\''
            && (i == 0 || !ident(c[i - 1]) || (c[i - 1] == 'b' && (i < 2 || !ident(c[i - 2]))))
        {
            // A char literal ('x', '\n', '\u{7f}'), or a lifetime ('a).
            if next == Some('\\') {
                let end = c[i + 2..]
                    .iter()
                    .position(|&x| x == '\'')
                    .map_or(c.len(), |p| i + 2 + p);
                blank(&mut out, i + 1, end);
                i = end + 1;
            } else if c.get(i + 2) == Some(&'\'') {
                blank(&mut out, i + 1, i + 2);
                i += 3;
            } else {
                i += 1;
            }
        } else {
            i += 1;
        }
    }
    out
}

/// A function found in a source file.
#[derive(Debug, PartialEq)]
struct FnSpan {
    name: String,
    /// 1-based line of the `fn` keyword.
    line: usize,
    /// Lines from the `fn` line to the closing brace, both counted.
    lines: usize,
    /// Its doc comment (the `///` lines right above it, attributes skipped).
    doc: String,
}

/// Every function with a body in `text` (nested ones too), by brace matching
/// on the code with comments and literals masked.
fn functions(text: &str) -> Vec<FnSpan> {
    let code = mask_non_code(text);
    let src: Vec<&str> = text.lines().collect();
    let line_of = |pos: usize| code[..pos].iter().filter(|&&x| x == '\n').count() + 1;
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    let mut found = Vec::new();
    let mut i = 0;
    while i + 2 < code.len() {
        let is_fn = code[i] == 'f'
            && code[i + 1] == 'n'
            && code[i + 2].is_whitespace()
            && (i == 0 || !ident(code[i - 1]));
        if !is_fn {
            i += 1;
            continue;
        }
        let mut j = i + 2;
        while j < code.len() && code[j].is_whitespace() {
            j += 1;
        }
        let name: String = code[j..].iter().take_while(|&&x| ident(x)).collect();
        if name.is_empty() {
            // `fn(u8) -> u8`, a function pointer type.
            i += 2;
            continue;
        }
        // The body's `{`, or `;` for a declaration without one.
        let mut depth = 0i64;
        let mut k = j;
        while k < code.len() {
            match code[k] {
                '(' | '[' => depth += 1,
                ')' | ']' => depth -= 1,
                '{' | ';' if depth == 0 => break,
                _ => {}
            }
            k += 1;
        }
        if k >= code.len() || code[k] == ';' {
            i = k;
            continue;
        }
        let mut braces = 0i64;
        let mut end = k;
        while end < code.len() {
            match code[end] {
                '{' => braces += 1,
                '}' => {
                    braces -= 1;
                    if braces == 0 {
                        break;
                    }
                }
                _ => {}
            }
            end += 1;
        }
        let (first, last) = (line_of(i), line_of(end.min(code.len() - 1)));
        let mut doc = Vec::new();
        for l in src[..first - 1].iter().rev() {
            let t = l.trim();
            if let Some(d) = t.strip_prefix("///") {
                doc.push(d.trim());
            } else if !(t.starts_with("#[") || t.starts_with("#![")) {
                break;
            }
        }
        doc.reverse();
        found.push(FnSpan {
            name,
            line: first,
            lines: last - first + 1,
            doc: doc.join(" "),
        });
        // Nested functions are found too: continue inside the body.
        i = k + 1;
    }
    found
}

/// The functions of `text` over [`MAX_FN_LINES`] whose doc comment gives no reason.
fn unexplained_long_functions(text: &str) -> Vec<FnSpan> {
    functions(text)
        .into_iter()
        .filter(|f| f.lines > MAX_FN_LINES && !f.doc.contains(LONG_REASON))
        .collect()
}

#[test]
fn no_long_function_without_a_reason() {
    let mut files = Vec::new();
    rust_files(&Path::new(ROOT).join("src"), &mut files);
    files.sort();
    let mut long = Vec::new();
    for f in &files {
        for s in unexplained_long_functions(&std::fs::read_to_string(f).unwrap()) {
            long.push(format!(
                "{}:{}: fn {} is {} lines",
                f.strip_prefix(ROOT).unwrap().display(),
                s.line,
                s.name,
                s.lines
            ));
        }
    }
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines whose doc comment does not say \
         \"{LONG_REASON}: <why>\" (split them, or say why not):\n{}",
        long.join("\n")
    );
}

#[test]
fn the_length_checker_counts_bodies_and_reads_reasons() {
    let body = |n: usize| "    let x = 1;\n".repeat(n);
    let code = format!(
        "/// Short.\nfn short() {{\n{}}}\n\
         /// Long by design: one arm per message.\n#[allow(clippy::x)]\npub fn explained() {{\n{}}}\n\
         // Not a doc comment.\nfn long_one(a: [u8; 2]) -> u8\nwhere u8: Copy\n{{\n    let s = \"}} fn inner_str() {{\";\n    let c = '{{';\n    let r = r#\"}}\"#;\n    /* }} */\n{}}}\n\
         trait T {{ fn declared(&self); }}\n\
         fn takes(f: fn(u8) -> u8) -> &'static str {{ fn nested() {{}} \"\" }}\n",
        body(10),
        body(90),
        body(80)
    );
    let fns = functions(&code);
    let names: Vec<&str> = fns.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["short", "explained", "long_one", "takes", "nested"]);
    assert_eq!(fns[0].lines, 12);
    assert_eq!(fns[0].doc, "Short.");
    assert_eq!(fns[1].lines, 92);
    assert!(fns[1].doc.starts_with(LONG_REASON), "{:?}", fns[1].doc);
    // fn line, where, `{`, four lines of masked braces, 80 body lines, `}`.
    assert_eq!(fns[2].lines, 2 + 1 + 4 + 80 + 1);
    assert_eq!(fns[2].doc, "");
    assert_eq!(fns[3].lines, 1);
    let long: Vec<String> = unexplained_long_functions(&code)
        .into_iter()
        .map(|f| f.name)
        .collect();
    assert_eq!(long, ["long_one"]);
}

// ---------------------------------------------------------------------------
// File size: no file in `src/` or `sim/` over `MAX_FILE_LINES` lines unless
// its opening `//!` comment says why (it must contain `BIG_REASON`).

/// Longest a source file may be, its test modules included.
const MAX_FILE_LINES: usize = 700;

/// What an oversized file's opening comment must say, followed by the reason.
const BIG_REASON: &str = "Over 700 lines by design";

/// Whether `text` is over [`MAX_FILE_LINES`] without a reason in its opening
/// `//!` comment (the inner doc lines before the first line of code).
fn oversized_without_reason(text: &str) -> Option<usize> {
    let lines = text.lines().count();
    if lines <= MAX_FILE_LINES {
        return None;
    }
    let opening: String = text
        .lines()
        .take_while(|l| l.trim_start().starts_with("//!") || l.trim().is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    (!opening.contains(BIG_REASON)).then_some(lines)
}

#[test]
fn no_oversized_file_without_a_reason() {
    let mut files = Vec::new();
    rust_files(&Path::new(ROOT).join("src"), &mut files);
    rust_files(&Path::new(ROOT).join("sim"), &mut files);
    files.sort();
    let big: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = oversized_without_reason(&std::fs::read_to_string(f).unwrap())?;
            Some(format!(
                "{}: {n} lines",
                f.strip_prefix(ROOT).unwrap().display()
            ))
        })
        .collect();
    assert!(
        big.is_empty(),
        "files over {MAX_FILE_LINES} lines whose opening //! comment does not say \
         \"{BIG_REASON}: <why>\" (cut them at a seam, or say why not):\n{}",
        big.join("\n")
    );
}

#[test]
fn the_size_checker_counts_lines_and_reads_the_opening_comment() {
    let body = "fn f() {}\n".repeat(MAX_FILE_LINES);
    assert_eq!(
        oversized_without_reason(&body),
        None,
        "exactly at the limit"
    );
    let over = format!("//! A module.\n{body}");
    assert_eq!(oversized_without_reason(&over), Some(MAX_FILE_LINES + 1));
    let explained = format!("//! A module.\n//!\n//! {BIG_REASON}: one table.\n{body}");
    assert_eq!(oversized_without_reason(&explained), None);
    // A reason further down the file is not the opening comment's.
    let buried = format!("//! A module.\n{body}//! {BIG_REASON}: late.\n");
    assert!(oversized_without_reason(&buried).is_some());
}
