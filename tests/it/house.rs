//! The house rules `src/lib.rs` states, checked on the source: a module
//! imports only modules on lower floors; nothing is re-exported from
//! another module or under another name; no source file grows past 720
//! lines without saying why at its top (the Rust core's `src/` and the
//! Python face's `python/src/`); `env` stands below the algorithm.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// `pub mod` name -> floor, from lib.rs's `// Floor N.` groups.
fn floors() -> BTreeMap<String, usize> {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let mut floor = None;
    let mut out = BTreeMap::new();
    for line in lib.lines() {
        if let Some(rest) = line.strip_prefix("// Floor ") {
            floor = Some(rest.trim_end_matches('.').parse::<usize>().unwrap());
        } else if let Some(m) = line.strip_prefix("pub mod ") {
            let m = m.trim_end_matches(';').to_string();
            out.insert(m, floor.expect("every module under a `// Floor N.` line"));
        }
    }
    out
}

/// Every `.rs` file under `dir` (or the file `dir.rs`).
fn files_of(module: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let single = src().join(format!("{module}.rs"));
    if single.exists() {
        out.push(single);
    }
    let mut stack = vec![src().join(module)];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The code lines of a file (comments dropped).
fn code_lines(p: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l.to_string()))
        .collect()
}

/// The crate modules a line names: `crate::m` and `use crate::{m, ...}`.
fn named_modules(line: &str, known: &BTreeMap<String, usize>) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        let list = rest.strip_prefix('{');
        let names: Vec<&str> = match list {
            Some(l) => l
                .split('}')
                .next()
                .unwrap()
                .split(',')
                .map(|s| s.trim().split("::").next().unwrap().trim())
                .collect(),
            None => vec![
                rest.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                    .next()
                    .unwrap(),
            ],
        };
        out.extend(
            names
                .into_iter()
                .filter(|n| known.contains_key(*n))
                .map(str::to_string),
        );
    }
    out
}

#[test]
fn no_module_imports_one_on_its_floor_or_above() {
    let floors = floors();
    assert!(floors.len() >= 20, "{floors:?}");
    let mut bad = Vec::new();
    for (m, &f) in &floors {
        for file in files_of(m) {
            for (n, line) in code_lines(&file) {
                for dep in named_modules(&line, &floors) {
                    if dep != *m && floors[&dep] >= f {
                        bad.push(format!(
                            "{}:{n}: {m} (floor {f}) names {dep} (floor {})",
                            file.display(),
                            floors[&dep]
                        ));
                    }
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_floor_check_sees_a_wrong_import() {
    // The checker itself: a line of `data` naming `train` is reported.
    let floors = floors();
    let named = named_modules(
        "use crate::{tensor::Tensor, train::settings::RunConfig};",
        &floors,
    );
    assert_eq!(named, ["tensor", "train"]);
    assert!(floors["train"] > floors["data"]);
    // The environments use no part of the algorithm: they stand below it,
    // beside the data (the bandit's reward is the environment's own).
    assert!(floors["env"] < floors["dac"] && floors["env"] <= floors["data"]);
    assert_eq!(
        named_modules("    let x = crate::dac::Agent::new();", &floors),
        ["dac"]
    );
}

#[test]
fn nothing_is_re_exported_from_elsewhere_or_renamed() {
    let floors = floors();
    let mut bad = Vec::new();
    for m in floors.keys() {
        for file in files_of(m) {
            for (n, line) in code_lines(&file) {
                let t = line.trim_start();
                if !t.starts_with("pub use ") {
                    continue;
                }
                let from_elsewhere =
                    t.starts_with("pub use crate::") || t.starts_with("pub use super::super");
                let renamed = t.contains(" as ");
                let glob = t.ends_with("::*;");
                if from_elsewhere || renamed || glob {
                    bad.push(format!("{}:{n}: {t}", file.display()));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn long_source_files_say_why() {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/src");
    assert!(python.join("lib.rs").is_file());
    let mut stack = vec![src(), python];
    let mut bad = Vec::new();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let lines = text.lines().count();
            let head: String = text.lines().take(30).collect::<Vec<_>>().join("\n");
            if lines > 720 && !head.contains("Long file:") {
                bad.push(format!("{}: {lines} lines", p.display()));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Every relative link and image of the Markdown files (README, the
/// guide, BENCHMARKS, ALGORITHM, the scripts' READMEs) names a file that
/// exists, relative to the file it is in.
#[test]
fn every_relative_link_in_the_docs_resolves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md"), root.join("BENCHMARKS.md")];
    let mut stack = vec![root.join("docs"), root.join("scripts")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                files.push(p);
            }
        }
    }
    assert!(files.len() > 10, "{files:?}");
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let mut rest = line;
            while let Some(i) = rest.find("](") {
                let after = &rest[i + 2..];
                let Some(j) = after.find(')') else { break };
                let target = after[..j].split('#').next().unwrap_or("");
                rest = &after[j..];
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                if !f.parent().unwrap().join(target).exists() {
                    bad.push(format!("{}:{}: {target}", f.display(), n + 1));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
