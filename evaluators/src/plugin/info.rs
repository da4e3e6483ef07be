//! What negotiation found about a plugin ([`PluginInfo`]): for `krigopt plugin info` and
//! `list`, and for the host's threading decisions.

use krigopt_plugin::ffi::*;
use std::fmt;
use std::path::PathBuf;

/// What negotiation found: for `krigopt plugin info` and `list`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PluginInfo {
    pub path: PathBuf,
    /// The negotiated ABI version (major is always 1).
    pub abi_major: u32,
    pub abi_minor: u32,
    /// The plugin's `struct_size` for its table.
    pub struct_size: u32,
    pub flags: u32,
    pub name: String,
    pub version: String,
    pub description: String,
    /// The negotiated table offers `evaluate_batch` (ABI 1.1) and the host uses it.
    pub batch: bool,
    /// The negotiated table offers `trace` (ABI 1.1).
    pub trace: bool,
}

impl PluginInfo {
    /// The flag names set, e.g. `["INSTANCE_SEND", "INSTANCES_PARALLEL"]`; unknown bits as hex.
    pub fn flag_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        let known = [
            (KRIGOPT_FLAG_INSTANCE_SEND, "INSTANCE_SEND"),
            (KRIGOPT_FLAG_INSTANCES_PARALLEL, "INSTANCES_PARALLEL"),
            (KRIGOPT_FLAG_STOCHASTIC, "STOCHASTIC"),
        ];
        let mut rest = self.flags;
        for (bit, name) in known {
            if self.flags & bit != 0 {
                names.push(name.to_owned());
                rest &= !bit;
            }
        }
        if rest != 0 {
            names.push(format!("{rest:#x}"));
        }
        names
    }

    /// Both `INSTANCE_SEND` and `INSTANCES_PARALLEL`: one instance per worker thread.
    pub fn parallel(&self) -> bool {
        let both = KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL;
        self.flags & both == both
    }

    pub fn instance_send(&self) -> bool {
        self.flags & KRIGOPT_FLAG_INSTANCE_SEND != 0
    }

    /// The ABI 1.1 entries the negotiated table offers, e.g. `["evaluate_batch", "trace"]`.
    pub fn entries_1_1(&self) -> Vec<&'static str> {
        let mut e = Vec::new();
        if self.batch {
            e.push("evaluate_batch");
        }
        if self.trace {
            e.push("trace");
        }
        e
    }
}

impl fmt::Display for PluginInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "name:        {}", self.name)?;
        writeln!(f, "version:     {}", self.version)?;
        writeln!(f, "description: {}", self.description)?;
        writeln!(f, "file:        {}", self.path.display())?;
        let entries = self.entries_1_1();
        if entries.is_empty() {
            writeln!(f, "abi:         {}.{}", self.abi_major, self.abi_minor)?;
        } else {
            writeln!(
                f,
                "abi:         {}.{} ({})",
                self.abi_major,
                self.abi_minor,
                entries.join(", ")
            )?;
        }
        let flags = self.flag_names();
        write!(
            f,
            "flags:       {}",
            if flags.is_empty() {
                "none".into()
            } else {
                flags.join(" | ")
            }
        )
    }
}
