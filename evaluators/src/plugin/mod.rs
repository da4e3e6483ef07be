//! The in-process host of dynamic-library evaluator plugins (docs/plugin-abi.md).
//!
//! Loading goes: [`resolve`] a `--plugin NAME|PATH` to an absolute file (discovery by name
//! searches `KRIGOPT_PLUGIN_PATH`, the executable's directory and `../lib/krigopt` relative to
//! it) → [`load`] it (dlopen, find `krigopt_plugin_entry_v1`, negotiate, validate the table) →
//! [`PluginLibrary::factory`] for a config (describe, validate the description, create a first
//! instance to surface config errors now rather than at the first evaluation).
//!
//! Nothing a plugin returns is trusted: every string is checked for NULL and UTF-8, the
//! description JSON is parsed and checked, sizes are checked on every call, and every error
//! names the file. Libraries are never unloaded (docs/pitfalls.md: `dlclose` of a Rust cdylib with
//! thread-local destructors can crash, and instances must not outlive their code), so each file
//! is loaded once per process and kept in a global registry.
//!
//! Threads follow the plugin's flags. With `INSTANCE_SEND` an instance lives inside its
//! [`PluginEvaluator`] and moves with it; without it, each instance is confined to a dedicated
//! thread that creates, evaluates and destroys it, and calls are forwarded over a channel.
//! Without `INSTANCES_PARALLEL`, [`EvaluatorFactory::max_parallel`] is 1 and, as a second line
//! of defence, evaluations of that library are serialised by a mutex.
//!
//! Files: `error` (errors, status names), `discovery` (search directories, resolution),
//! `listing` (`plugin list`), `info` (what negotiation found), `library` (dlopen and
//! negotiation), `describe` (the description protocol and its JSON), `instance` (a C instance
//! and its status mapping), `batch` and `trace` (the ABI 1.1 entries on an instance), `backend`
//! (an instance moved with its evaluator or confined to a thread), `factory` (the
//! [`crate::Evaluator`] face).

mod backend;
mod batch;
mod describe;
mod discovery;
mod error;
mod factory;
mod info;
mod instance;
mod library;
mod listing;
mod trace;

pub use describe::{parse_description, Described};
pub use discovery::{
    candidate_file_names, find_plugin, find_plugin_in, is_path_spec, resolve, search_dirs,
    PLUGIN_PATH_ENV,
};
pub use error::{status_name, PluginError};
pub use factory::{factory, PluginEvaluator, PluginFactory};
pub use info::PluginInfo;
pub use library::{load, load_with, open, LoadOptions, PluginLibrary, ABI_MINOR_ENV};
pub use listing::{list_plugins, PluginListing};
pub use trace::MAX_TRACE_VALUES;
