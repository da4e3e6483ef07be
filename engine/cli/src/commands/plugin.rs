//! `krigopt plugin list|info`: what discovery finds and what one plugin negotiates and
//! describes (docs/plugin-abi.md).
//!
//! Both commands follow the CLI rule that human text goes to stderr and one machine-readable
//! JSON document goes to stdout, so `krigopt plugin info microgrid | jq .problem.inputs` works
//! while a person at a terminal still sees a readable summary above the JSON.
//!
//! A plugin that cannot be opened or described is a configuration problem (exit 2) whose
//! message comes from the host (`krigopt_evaluators::plugin::PluginError`): it names the file
//! and says what was expected, or, for a name not found, lists every directory searched.

use super::Failure;
use clap::{Args, Subcommand};
use krigopt::settings::evaluator::apply_sets;
use krigopt::settings::file::FileConfig;
use krigopt_evaluators::plugin::{self, PluginListing};
use serde_json::{json, Value};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum PluginCommand {
    /// Plugins found in the discovery directories (KRIGOPT_PLUGIN_PATH, next to krigopt,
    /// ../lib/krigopt), in search order; a name found again later is marked as shadowed.
    List,
    /// One plugin's negotiated ABI version, flags, name, version and problem description.
    Info(InfoArgs),
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// A plugin name (searched like `run --plugin NAME`) or the path of a shared library.
    #[arg(value_name = "NAME|PATH")]
    pub plugin: String,
    /// Configuration file whose [evaluator] table configures the description.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Plugin option override, `key=value` (value parsed as JSON, else a string).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

pub fn run(cmd: &PluginCommand) -> Result<(), Failure> {
    match cmd {
        PluginCommand::List => list(),
        PluginCommand::Info(args) => info(args),
    }
}

fn listing_json(l: &PluginListing) -> Value {
    let mut v = json!({
        "name": l.name,
        "path": l.path.display().to_string(),
        "shadowed_by": l.shadowed_by.as_ref().map(|p| p.display().to_string()),
    });
    match &l.info {
        Ok(i) => {
            v["version"] = json!(i.version);
            v["description"] = json!(i.description);
            v["abi"] = json!(format!("{}.{}", i.abi_major, i.abi_minor));
            v["flags"] = json!(i.flag_names());
            v["error"] = Value::Null;
        }
        Err(e) => v["error"] = json!(e.to_string()),
    }
    v
}

fn list() -> Result<(), Failure> {
    let dirs = plugin::search_dirs();
    let found = plugin::list_plugins();
    eprintln!("searched, in order:");
    for d in &dirs {
        eprintln!("  {}", d.display());
    }
    if found.is_empty() {
        eprintln!(
            "no plugins found (a plugin is a libkrigopt_NAME.so or, outside the executable's \
             directory, a libNAME.so; add directories with {})",
            plugin::PLUGIN_PATH_ENV
        );
    }
    for l in &found {
        let what = match &l.info {
            Ok(i) => format!("{} — {}", i.version, i.description),
            Err(e) => format!("cannot be loaded: {e}"),
        };
        eprintln!("{:<16} {what}", l.name);
        eprintln!("{:<16} {}", "", l.path.display());
        if let Some(winner) = &l.shadowed_by {
            eprintln!(
                "{:<16} (shadowed: --plugin {} loads {})",
                "",
                l.name,
                winner.display()
            );
        }
    }
    let doc = json!({
        "searched": dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
        "plugins": found.iter().map(listing_json).collect::<Vec<_>>(),
    });
    print_json(&doc)
}

fn info(args: &InfoArgs) -> Result<(), Failure> {
    let file = match &args.config {
        Some(p) => FileConfig::read(p)?,
        None => FileConfig::default(),
    };
    let mut options = file.evaluator;
    apply_sets(&mut options, &args.sets)?;
    let lib = plugin::open(&args.plugin).map_err(|e| Failure::Usage(e.to_string()))?;
    let config = if options.is_empty() {
        String::new()
    } else {
        Value::Object(options).to_string()
    };
    let doc = lib
        .info_document(&config)
        .map_err(|e| Failure::Usage(e.to_string()))?;
    eprintln!("{}", lib.info());
    eprint!("{}", describe_problem(&doc["problem"]));
    print_json(&doc)
}

/// The human view of a problem description: inputs with their bounds, outputs (the first is
/// the objective, minimised), traces and the run defaults.
fn describe_problem(p: &Value) -> String {
    let mut o = String::new();
    let num = |v: &Value| v.as_f64().map_or_else(|| v.to_string(), |x| x.to_string());
    if let Some(inputs) = p["inputs"].as_array() {
        o.push_str(&format!("inputs ({}):\n", inputs.len()));
        for i in inputs {
            o.push_str(&format!(
                "  {:<14} [{}, {}]\n",
                i["name"].as_str().unwrap_or("?"),
                num(&i["lower"]),
                num(&i["upper"])
            ));
        }
    }
    if let Some(outputs) = p["outputs"].as_array() {
        let names: Vec<&str> = outputs
            .iter()
            .map(|o| o["name"].as_str().or_else(|| o.as_str()).unwrap_or("?"))
            .collect();
        if let Some((first, rest)) = names.split_first() {
            o.push_str(&format!("objective:     {first} (minimised)\n"));
            if !rest.is_empty() {
                o.push_str(&format!("observations:  {}\n", rest.join(", ")));
            }
        }
    }
    if let Some(traces) = p["traces"].as_array().filter(|t| !t.is_empty()) {
        let names: Vec<&str> = traces.iter().filter_map(|t| t["name"].as_str()).collect();
        o.push_str(&format!("traces:        {}\n", names.join(", ")));
    }
    if let Some(d) = p["run_defaults"].as_object().filter(|d| !d.is_empty()) {
        let parts: Vec<String> = d.iter().map(|(k, v)| format!("{k} {v}")).collect();
        o.push_str(&format!("run defaults:  {}\n", parts.join(", ")));
    }
    if p["stochastic"].as_bool() == Some(true) {
        o.push_str("stochastic:    yes (results depend on the seed; use --repeats)\n");
    }
    o
}

/// Writes `doc` pretty-printed to stdout. A closed pipe (`... | head`) is not an error: the
/// reader has what it wanted, and `println!` would panic instead.
pub(super) fn print_json(doc: &Value) -> Result<(), Failure> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(doc).map_err(|e| Failure::Run(e.to_string()))?;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Failure::Run(format!("writing to stdout: {e}")))
        }
        _ => Ok(()),
    }
}
