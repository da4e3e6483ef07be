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
}

impl fmt::Display for PluginInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "name:        {}", self.name)?;
        writeln!(f, "version:     {}", self.version)?;
        writeln!(f, "description: {}", self.description)?;
        writeln!(f, "file:        {}", self.path.display())?;
        writeln!(f, "abi:         {}.{}", self.abi_major, self.abi_minor)?;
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
