//! The documentation lives in the repository and says what the code does: the README's table
//! of summary fields is the code's table (`summary::FIELDS`), its links into docs/ resolve, and
//! no document points outside the repository.

use atwood::summary::FIELDS;
use std::collections::BTreeSet;
use std::path::Path;

fn read(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel))
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The backticked names in the first column of the table under the heading `heading`.
fn first_column(text: &str, heading: &str) -> Vec<String> {
    let start = text
        .find(heading)
        .unwrap_or_else(|| panic!("no {heading:?}"));
    let mut names = Vec::new();
    let rows = text[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2);
    for row in rows {
        let cell = row.split('|').nth(1).unwrap_or_default();
        names.extend(cell.split('`').skip(1).step_by(2).map(str::to_string));
    }
    names
}

#[test]
fn the_readme_table_lists_every_summary_field_once() {
    let names = first_column(&read("README.md"), "## Summary fields");
    let listed: BTreeSet<&str> = names.iter().map(String::as_str).collect();
    assert_eq!(listed.len(), names.len(), "a field listed twice: {names:?}");
    let fields: BTreeSet<&str> = FIELDS.iter().map(|f| f.name).collect();
    assert_eq!(listed, fields, "README table against summary::FIELDS");
}

#[test]
fn the_readme_starts_with_the_two_commands_and_its_links_resolve() {
    let readme = read("README.md");
    let block: Vec<&str> = readme
        .lines()
        .skip_while(|l| !l.starts_with("```"))
        .skip(1)
        .take(2)
        .collect();
    assert!(
        block[0].starts_with("cargo run --release -- sweep sweeps/"),
        "{block:?}"
    );
    assert!(block[1].starts_with("cargo test --release"), "{block:?}");
    let sweep = block[0].split_whitespace().nth(5).unwrap();
    assert!(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(sweep).is_file(),
        "{sweep}"
    );
    for link in readme.split("](").skip(1) {
        let target = link.split(')').next().unwrap().split('#').next().unwrap();
        if !target.starts_with("http") {
            assert!(
                Path::new(env!("CARGO_MANIFEST_DIR")).join(target).exists(),
                "README links to {target}, which is not in the repository"
            );
        }
    }
}

#[test]
fn no_document_points_outside_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    for dir in ["docs", "src", "kernels", "sweeps"] {
        for e in walk(&root.join(dir)) {
            files.push(e);
        }
    }
    for f in files {
        // Binary files too (the bundled font, the README's picture), read as lossy text.
        let text = String::from_utf8_lossy(&std::fs::read(&f).unwrap()).into_owned();
        assert!(
            !text.contains("../shared") && !text.contains("MODEL.md"),
            "{} refers to a file outside the repository",
            f.display()
        );
    }
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
