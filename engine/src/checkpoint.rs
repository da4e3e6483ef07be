//! Checkpoints: a versioned, checksummed binary snapshot of a run, written atomically.
//!
//! Layout (little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `KRIGOPTC` |
//! | 4 | format version ([`FORMAT_VERSION`]) |
//! | 8 | payload length |
//! | 8 | FNV-1a 64 checksum of the payload |
//! | n | payload: bincode 2 (standard config) of the state |
//!
//! This is the only module that knows the encoding, so bincode (pinned at `=2.0.1`: 3.x is an
//! empty crate and the project is unmaintained) can be swapped without touching the rest.
//! Files are written to `NAME.tmp`, synced, then renamed over `NAME`, so a crash leaves either
//! the old or the new checkpoint, never a torn one.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const MAGIC: [u8; 8] = *b"KRIGOPTC";
/// 2: the candidate strategy's state remembers the theta of its last full search.
/// 3: the surrogate's alternative correlation families, the family kept with that theta, and
/// the candidate strategy's failure count at wide steps and its adaptive budget.
/// 4: the surrogate's theta search (`optimizer`, `gradient_local_searches`).
/// 5: restart design points have their own origin and the optimizer counts restarts; the run
/// state records the dispatch mode and the consecutive-failure limit.
/// 6: a trial keeps every declared output of its result (`outputs`) and its measured noise
/// variance (`y_var`); the optimizer configuration records the output roles (objective,
/// constraints) and the surrogate its nugget mode `replicates` (`replicate_noise`).
/// 7: several objectives: the optimizer keeps its Pareto archive, the configuration the
/// hypervolume's reference point; the candidate strategy's local phase has its own trend
/// (`LocalSettings::trend`).
/// 8: the strategy `ei-candidate` (EI and candidate steps in turn, with its turn counter),
/// appended as the last variant of the strategy's state and configuration, so a version-7
/// payload decoded unchanged.
/// 9: the candidate strategy's late phase (`CandidateSettings::late`, LogEI in the last part
/// of the budget): a field inside the candidate settings, so older payloads no longer decode.
/// 10: the late phase's early start (`LateSettings::early`, a field inside the late settings),
/// its count of screened strategy candidates (`LateSettings::candidates_per_dim`) and the
/// candidate strategy's last verdict on the early start (`late_confident`), so version 9 no
/// longer decodes.
pub const FORMAT_VERSION: u32 = 10;
/// The oldest format version whose payload decodes as the current one.
pub const OLDEST_READABLE: u32 = 10;
const HEADER: usize = 8 + 4 + 8 + 8;

/// The versions a krigopt reads, for the version error: "version 9" or "versions 7 to 8".
fn readable(oldest: u32, newest: u32) -> String {
    match oldest == newest {
        true => format!("version {newest}"),
        false => format!("versions {oldest} to {newest}"),
    }
}
/// Refuse absurd payload sizes before allocating (a corrupt length field).
const MAX_PAYLOAD: u64 = 1 << 32;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a krigopt checkpoint (bad magic bytes)", path.display())]
    BadMagic { path: PathBuf },
    #[error("{}: checkpoint format version {found}, this krigopt reads {}", path.display(), readable(*oldest, *expected))]
    Version {
        path: PathBuf,
        found: u32,
        oldest: u32,
        expected: u32,
    },
    #[error("{}: truncated checkpoint: {found} bytes, expected {expected}", path.display())]
    Truncated {
        path: PathBuf,
        found: u64,
        expected: u64,
    },
    #[error("{}: corrupt checkpoint: checksum {found:016x}, expected {expected:016x}", path.display())]
    Checksum {
        path: PathBuf,
        found: u64,
        expected: u64,
    },
    #[error("{}: checkpoint payload does not decode: {message}", path.display())]
    Decode { path: PathBuf, message: String },
    #[error("cannot encode the checkpoint: {0}")]
    Encode(String),
}

/// FNV-1a, 64 bit (Fowler, Noll & Vo): simple and enough to detect corruption.
fn fnv1a(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Encodes `state` into the envelope.
pub fn encode<T: Serialize>(state: &T) -> Result<Vec<u8>, CheckpointError> {
    let payload = bincode::serde::encode_to_vec(state, bincode::config::standard())
        .map_err(|e| CheckpointError::Encode(e.to_string()))?;
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Decodes an envelope; `path` names the file in errors.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T, CheckpointError> {
    let p = || path.to_path_buf();
    if bytes.len() < 8 || bytes[..8] != MAGIC {
        return Err(CheckpointError::BadMagic { path: p() });
    }
    if bytes.len() < HEADER {
        return Err(CheckpointError::Truncated {
            path: p(),
            found: bytes.len() as u64,
            expected: HEADER as u64,
        });
    }
    let word = |r: std::ops::Range<usize>| {
        let mut b = [0u8; 8];
        b[..r.len()].copy_from_slice(&bytes[r]);
        u64::from_le_bytes(b)
    };
    let version = word(8..12) as u32;
    if !(OLDEST_READABLE..=FORMAT_VERSION).contains(&version) {
        return Err(CheckpointError::Version {
            path: p(),
            found: version,
            oldest: OLDEST_READABLE,
            expected: FORMAT_VERSION,
        });
    }
    let len = word(12..20);
    let sum = word(20..28);
    let expected_total = (HEADER as u64).saturating_add(len.min(MAX_PAYLOAD));
    if len > MAX_PAYLOAD || bytes.len() as u64 != expected_total {
        return Err(CheckpointError::Truncated {
            path: p(),
            found: bytes.len() as u64,
            expected: expected_total,
        });
    }
    let payload = &bytes[HEADER..];
    let found = fnv1a(payload);
    if found != sum {
        return Err(CheckpointError::Checksum {
            path: p(),
            found,
            expected: sum,
        });
    }
    let (state, used) = decode_payload(payload).map_err(|e| CheckpointError::Decode {
        path: p(),
        message: e.to_string(),
    })?;
    if used != payload.len() {
        return Err(CheckpointError::Decode {
            path: p(),
            message: format!("{} trailing bytes", payload.len() - used),
        });
    }
    Ok(state)
}

/// bincode with an allocation limit tied to the payload's size: a crafted length prefix (a
/// string "of 4 GB" in a 600-byte file, found by fuzzing) must not allocate far more than the
/// file could hold. bincode claims `len × size_of::<T>()` for a container before reading it,
/// and decoded structs are larger than their varint encoding, so the limit is 64× the payload
/// (rounded up to the next rung; bincode takes it as a const generic, hence the ladder).
fn decode_payload<T: DeserializeOwned>(
    payload: &[u8],
) -> Result<(T, usize), bincode::error::DecodeError> {
    use bincode::config::standard;
    use bincode::serde::decode_from_slice;
    match payload.len() {
        ..=0x1000 => decode_from_slice(payload, standard().with_limit::<0x4_0000>()),
        0x1001..=0x4000 => decode_from_slice(payload, standard().with_limit::<0x10_0000>()),
        0x4001..=0x1_0000 => decode_from_slice(payload, standard().with_limit::<0x40_0000>()),
        0x1_0001..=0x4_0000 => decode_from_slice(payload, standard().with_limit::<0x100_0000>()),
        0x4_0001..=0x10_0000 => decode_from_slice(payload, standard().with_limit::<0x400_0000>()),
        0x10_0001..=0x40_0000 => decode_from_slice(payload, standard().with_limit::<0x1000_0000>()),
        _ => decode_from_slice(payload, standard().with_limit::<{ 1 << 32 }>()),
    }
}

/// Writes `state` to `path` atomically (temp file, fsync, rename).
pub fn save<T: Serialize>(state: &T, path: &Path) -> Result<(), CheckpointError> {
    let bytes = encode(state)?;
    let tmp = path.with_extension("bin.tmp");
    let io = |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    };
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

/// Reads a checkpoint written by [`save`].
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct S {
        a: Vec<f64>,
        b: String,
        c: Option<u64>,
    }

    fn sample() -> S {
        S {
            a: vec![0.1, f64::NAN, -3.5e300],
            b: "trial".into(),
            c: Some(7),
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let bytes = encode(&sample()).unwrap();
        let back: S = decode(&bytes, Path::new("c.bin")).unwrap();
        assert_eq!(back.a[0].to_bits(), 0.1f64.to_bits());
        assert!(back.a[1].is_nan());
        assert_eq!(back.b, "trial");
    }

    #[test]
    fn corruption_is_named() {
        let p = Path::new("run/checkpoint.bin");
        let bytes = encode(&sample()).unwrap();
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        let e = decode::<S>(&flipped, p).unwrap_err().to_string();
        assert!(
            e.contains("run/checkpoint.bin") && e.contains("checksum"),
            "{e}"
        );
        let e = decode::<S>(&bytes[..bytes.len() - 3], p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated"), "{e}");
        let mut v = bytes.clone();
        v[8] = (FORMAT_VERSION + 1) as u8;
        let e = decode::<S>(&v, p).unwrap_err().to_string();
        assert!(
            e.contains(&format!("format version {}", FORMAT_VERSION + 1))
                && e.contains(&format!(
                    "reads {}",
                    readable(OLDEST_READABLE, FORMAT_VERSION)
                )),
            "{e}"
        );
        assert_eq!(readable(9, 9), "version 9");
        assert_eq!(readable(7, 8), "versions 7 to 8");
        v[8] = (OLDEST_READABLE - 1) as u8;
        let e = decode::<S>(&v, p).unwrap_err().to_string();
        assert!(
            e.contains(&format!("version {}", OLDEST_READABLE - 1)),
            "{e}"
        );
        v[8] = OLDEST_READABLE as u8;
        assert!(
            decode::<S>(&v, p).is_ok(),
            "the oldest readable version decodes"
        );
        let e = decode::<S>(b"hello world", p).unwrap_err().to_string();
        assert!(e.contains("bad magic"), "{e}");
        let e = decode::<S>(&bytes[..10], p).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
    }

    #[test]
    fn a_crafted_length_prefix_does_not_allocate_beyond_the_payload() {
        // A valid envelope around a payload that claims a 4 GB string: a decode error, fast.
        let mut payload = vec![0u8; 16];
        payload[0] = 252; // bincode varint tag for a u32 length
        payload[1..5].copy_from_slice(&4_054_446_505u32.to_le_bytes());
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        let e = decode::<String>(&bytes, Path::new("x.bin"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("does not decode") && e.contains("LimitExceeded"),
            "{e}"
        );
    }

    #[test]
    fn optimizer_states_of_every_size_round_trip() {
        use crate::optimizer::{Optimizer, OptimizerConfig, Outcome, StrategyConfig};
        use crate::space::Space;
        let space = Space::from_bounds(&[(0.0, 1.0); 5]).unwrap();
        let config = OptimizerConfig::new(StrategyConfig::Random, 0, None, 3);
        let mut opt = Optimizer::new(space, config).unwrap();
        for n in 1..=600 {
            for a in opt.ask(1) {
                let y = a.x.iter().sum::<f64>();
                opt.tell(a.trial, Outcome::Value(y)).unwrap();
            }
            if n % 37 == 0 || n == 600 {
                let bytes = encode(&opt).unwrap();
                let back: Optimizer = decode(&bytes, Path::new("c.bin")).unwrap();
                assert_eq!(encode(&back).unwrap(), bytes, "{n} trials");
            }
        }
    }

    #[test]
    fn save_is_atomic_and_loads() {
        let dir = std::env::temp_dir().join(format!("krigopt-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        save(&sample(), &path).unwrap();
        assert!(!dir.join("checkpoint.bin.tmp").exists());
        let back: S = load(&path).unwrap();
        assert_eq!(back.c, Some(7));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
