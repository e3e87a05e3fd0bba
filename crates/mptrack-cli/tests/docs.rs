//! The documents point at files that exist (issue 20: docs/scenario.md named the
//! single-track plant at a path it never had).

use std::path::Path;

#[test]
fn every_repository_path_the_documents_name_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut docs = vec![root.join("README.md"), root.join("ARCHITECTURE.md")];
    for e in std::fs::read_dir(root.join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            docs.push(p);
        }
    }
    let mut checked = 0;
    let mut missing = Vec::new();
    for doc in &docs {
        let text = std::fs::read_to_string(doc).unwrap();
        // Backticked paths of the repository: `crates/...`, `scripts/...`, ...
        for (i, token) in text.split('`').enumerate() {
            let is_code = i % 2 == 1;
            let rooted = ["crates/", "scripts/", "scenarios/", "examples/", "docs/"]
                .iter()
                .any(|r| token.starts_with(r));
            // Patterns and placeholders (`scenarios/*.toml`, `fuzz/corpus/TARGET`) and
            // command lines are not paths.
            let plain = !token.contains([' ', '*', '{', '<', '$']) && !token.contains("TARGET");
            if is_code && rooted && plain {
                let path = token.trim_end_matches([',', '.', ':', ')']);
                let path = path.split(['#', ':']).next().unwrap();
                checked += 1;
                if !root.join(path).exists() {
                    missing.push(format!("{}: {path}", doc.display()));
                }
            }
        }
    }
    assert!(checked > 50, "only {checked} paths found");
    assert!(missing.is_empty(), "missing:\n{}", missing.join("\n"));
}
