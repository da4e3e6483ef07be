//! The repository's documents are the contract (docs/README.md): every flag the binary accepts
//! is described in docs/cli.md, every document in docs/ is reachable from the README, and the
//! documents' links point at files that exist.

use krigopt_tests::{krigopt, workspace_root};
use std::collections::BTreeSet;

/// The subcommands of `krigopt`, and of `krigopt NAME`, as `--help` lists them.
fn subcommands(path: &[&str]) -> Vec<String> {
    let mut args: Vec<&str> = path.to_vec();
    args.push("--help");
    let out = krigopt(&args);
    assert!(out.status.success(), "krigopt {args:?} failed");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut names = Vec::new();
    let mut in_commands = false;
    for line in text.lines() {
        if line.starts_with("Commands:") {
            in_commands = true;
            continue;
        }
        if in_commands {
            if line.trim().is_empty() || !line.starts_with("  ") {
                break;
            }
            let name = line.split_whitespace().next().unwrap_or("");
            if name != "help" && !name.is_empty() {
                names.push(name.to_string());
            }
        }
    }
    names
}

/// The long flags in one `--help` text (`--name`, without `--help` and `--version`).
fn flags(help: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    for line in help.lines() {
        let t = line.trim_start();
        if !t.starts_with('-') {
            continue;
        }
        // The flag part of an option line ends where its help text begins (two spaces).
        let head = t.split("  ").next().unwrap_or("");
        for word in head.split([' ', ',', '=', '<', '[']) {
            if let Some(name) = word.strip_prefix("--") {
                let name = name.trim_end_matches(['.', ':']);
                if !name.is_empty() && name != "help" && name != "version" {
                    found.insert(format!("--{name}"));
                }
            }
        }
    }
    found
}

#[test]
fn every_flag_of_every_subcommand_is_in_docs_cli_md() {
    let doc = std::fs::read_to_string(workspace_root().join("docs/cli.md")).expect("docs/cli.md");
    let mut checked = 0;
    let mut missing = Vec::new();
    let mut commands: Vec<Vec<String>> = subcommands(&[]).into_iter().map(|c| vec![c]).collect();
    let mut i = 0;
    while i < commands.len() {
        let path: Vec<&str> = commands[i].iter().map(String::as_str).collect();
        for sub in subcommands(&path) {
            let mut p = commands[i].clone();
            p.push(sub);
            commands.push(p);
        }
        i += 1;
    }
    assert!(
        commands.len() >= 8,
        "too few subcommands found: {commands:?}"
    );
    for path in &commands {
        let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
        args.push("--help");
        let out = krigopt(&args);
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        for flag in flags(&help) {
            checked += 1;
            // A flag counts as documented where the text names it as code: `--flag` or
            // `--flag VALUE`.
            if !doc.contains(&format!("`{flag}")) {
                missing.push(format!("krigopt {} {flag}", path.join(" ")));
            }
        }
    }
    assert!(
        checked > 40,
        "only {checked} flags found: the --help parser broke"
    );
    assert!(
        missing.is_empty(),
        "flags missing from docs/cli.md:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_readme_links_every_document_and_links_resolve() {
    let root = workspace_root();
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let mut docs = Vec::new();
    for entry in std::fs::read_dir(root.join("docs")).expect("docs/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "md") {
            docs.push(path);
        }
    }
    assert!(docs.len() >= 6, "docs/ holds {} documents", docs.len());
    for path in &docs {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        assert!(
            readme.contains(&format!("](docs/{name})")),
            "README.md does not link docs/{name}"
        );
    }
    // Relative Markdown links in the README and the documents name files that exist.
    let mut texts = vec![(root.join("README.md"), readme)];
    for path in &docs {
        texts.push((path.clone(), std::fs::read_to_string(path).expect("doc")));
    }
    for (path, text) in &texts {
        let base = path.parent().expect("folder");
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = rest[..end].split('#').next().unwrap_or("");
            if target.is_empty() || target.contains("://") || target.contains(' ') {
                continue;
            }
            assert!(
                base.join(target).exists(),
                "{}: link to {target}, which does not exist",
                path.display()
            );
        }
    }
}

/// The README's quickstart worker is `krigopt init`'s, shortened: every code line it shows is in
/// the file `init` writes (comments aside), so the two cannot drift apart.
#[test]
fn the_readme_worker_is_the_one_init_writes() {
    let root = workspace_root();
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let start = readme
        .find("# mysim/worker.py")
        .expect("the README shows mysim/worker.py");
    let block = &readme[start
        ..readme[start..]
            .find("```")
            .map_or(readme.len(), |e| start + e)];
    let dir = krigopt_tests::scratch_dir("readme-init");
    let out = krigopt(&["init", dir.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", krigopt_tests::describe(&out));
    let written = std::fs::read_to_string(dir.join("worker.py")).expect("worker.py");
    let code = |l: &str| l.split(" #").next().unwrap_or("").trim_end().to_string();
    let template: Vec<String> = written.lines().map(code).collect();
    let mut shown = 0;
    for line in block.lines().skip(1) {
        let c = code(line);
        if c.trim().is_empty() || c.trim_start().starts_with('#') {
            continue;
        }
        shown += 1;
        assert!(
            template.contains(&c),
            "README worker line not in init's worker.py: {c:?}"
        );
    }
    assert!(
        shown >= 12,
        "only {shown} code lines found in the README's worker"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
