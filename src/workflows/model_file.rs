//! Model files: a large trained model as one compact binary file under `<data>/models/`,
//! which its catalog row points at with the file's size and SHA-256.
//!
//! ```text
//! offset 0   16 bytes  magic "\x89GRASPDB-MODEL\r\n" (binary-safe: a text transfer breaks it)
//! offset 16   4 bytes  container version, little-endian u32 (this build: 2)
//! offset 20   …        one zstd frame of the model in CBOR (RFC 8949)
//! ```
//!
//! The name is `<kind>-<first 16 hex digits of the file's SHA-256>.gdbm`. A file is written
//! next to its final name, synced, renamed and its folder synced before the catalog row is
//! added, so a row never points at a half-written file; an interrupted save leaves at most a
//! `.tmp` file that no row names. Every load checks, in this order: the path stays under
//! `models/`, the size and the checksum against the row, the magic, the version, then decodes
//! at most [`MAX_DECODED_BYTES`].

use std::io::{Read, Write};
use std::path::{Component, Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::catalog::ModelFile;

/// The first 16 bytes of every model file.
pub const MAGIC: &[u8; 16] = b"\x89GRASPDB-MODEL\r\n";
/// The container version this build writes and reads.
pub const CONTAINER_VERSION: u32 = 2;
/// The largest model file this build opens.
pub const MAX_FILE_BYTES: u64 = 2 << 30;
/// The most a model may decode to (the 7-class silhouette model is about 90 MB of CBOR).
pub const MAX_DECODED_BYTES: u64 = 4 << 30;
/// The folder under the data directory.
pub const MODELS_DIR: &str = "models";
const ZSTD_LEVEL: i32 = 3;

/// Why a model file cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("the model file {} is missing (the catalog row names it; was the data directory copied without models/?)", path.display())]
    Missing { path: PathBuf },
    #[error("the model file {} has {found} bytes, its catalog row says {expected}: truncated or replaced", path.display())]
    Size { path: PathBuf, expected: u64, found: u64 },
    #[error("the model file {} does not match its catalog row's SHA-256: it was changed or damaged", path.display())]
    Checksum { path: PathBuf },
    #[error("{} is not a graspdb model file (bad magic)", path.display())]
    NotAModelFile { path: PathBuf },
    #[error(
        "the model file {} is format {found}, newer than this build reads ({expected}): upgrade graspdb, \
         or train the model again with this one (`graspdb train posture ...`)",
        path.display()
    )]
    Newer { path: PathBuf, found: u32, expected: u32 },
    #[error("the model file {} is format {found}, which no build writes (this build reads {expected})", path.display())]
    Unknown { path: PathBuf, found: u32, expected: u32 },
    #[error("the model file {} does not decode: {detail}", path.display())]
    Decode { path: PathBuf, detail: String },
    #[error("the model does not encode: {0}")]
    Encode(String),
    #[error("model file path {0:?} in the catalog is not a file under models/")]
    BadPath(String),
    #[error("the model file {} is {bytes} bytes, more than the {MAX_FILE_BYTES} this build opens", path.display())]
    TooLarge { path: PathBuf, bytes: u64 },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ModelFileError + '_ {
    move |source| ModelFileError::Io { path: path.to_path_buf(), source }
}

/// Encodes `value` as a model file's bytes (magic, version, zstd CBOR).
pub fn encode(value: &impl Serialize) -> Result<Vec<u8>, ModelFileError> {
    let mut out = Vec::with_capacity(1 << 20);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&CONTAINER_VERSION.to_le_bytes());
    let mut z = zstd::stream::write::Encoder::new(out, ZSTD_LEVEL)
        .map_err(|e| ModelFileError::Encode(e.to_string()))?;
    ciborium::into_writer(value, &mut z).map_err(|e| ModelFileError::Encode(e.to_string()))?;
    z.finish().map_err(|e| ModelFileError::Encode(e.to_string()))
}

/// Decodes a model file's bytes, checking magic and version. `path` names the file in errors.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T, ModelFileError> {
    if bytes.len() < MAGIC.len() + 4 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ModelFileError::NotAModelFile { path: path.to_path_buf() });
    }
    let mut v = [0u8; 4];
    v.copy_from_slice(&bytes[MAGIC.len()..MAGIC.len() + 4]);
    let found = u32::from_le_bytes(v);
    match found.cmp(&CONTAINER_VERSION) {
        std::cmp::Ordering::Greater => {
            return Err(ModelFileError::Newer {
                path: path.to_path_buf(),
                found,
                expected: CONTAINER_VERSION,
            })
        }
        std::cmp::Ordering::Less => {
            return Err(ModelFileError::Unknown {
                path: path.to_path_buf(),
                found,
                expected: CONTAINER_VERSION,
            })
        }
        std::cmp::Ordering::Equal => {}
    }
    let decode_err = |detail: String| ModelFileError::Decode { path: path.to_path_buf(), detail };
    let z =
        zstd::stream::read::Decoder::new(&bytes[MAGIC.len() + 4..]).map_err(|e| decode_err(e.to_string()))?;
    let mut bounded = z.take(MAX_DECODED_BYTES);
    let value = ciborium::from_reader(&mut bounded).map_err(|e| decode_err(e.to_string()))?;
    // Anything after the value is a damaged or foreign file, not padding.
    let mut rest = [0u8; 1];
    match bounded.read(&mut rest) {
        Ok(0) => Ok(value),
        Ok(_) => Err(decode_err("bytes after the model".into())),
        Err(e) => Err(decode_err(e.to_string())),
    }
}

/// Writes `value` as `<root>/models/<kind>-<sha16>.gdbm` (durably: tmp, fsync, rename,
/// fsync of the folder) and returns the row's [`ModelFile`].
pub fn write(root: &Path, kind: &str, value: &impl Serialize) -> Result<ModelFile, ModelFileError> {
    let bytes = encode(value)?;
    let sha = hex::encode(Sha256::digest(&bytes));
    let dir = root.join(MODELS_DIR);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let name = format!("{kind}-{}.gdbm", &sha[..16]);
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        let path = dir.join(&name);
        std::fs::rename(&tmp, &path).map_err(io(&path))?;
        std::fs::File::open(&dir).and_then(|d| d.sync_all()).map_err(io(&dir))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    Ok(ModelFile { path: format!("{MODELS_DIR}/{name}"), bytes: bytes.len() as u64, sha256: sha })
}

/// The file a row names, refusing anything but a plain file name under `models/`.
pub fn resolve(root: &Path, file: &ModelFile) -> Result<PathBuf, ModelFileError> {
    let rel = Path::new(&file.path);
    let mut parts = rel.components();
    let ok = matches!(parts.next(), Some(Component::Normal(d)) if d == MODELS_DIR)
        && matches!(parts.next(), Some(Component::Normal(_)))
        && parts.next().is_none();
    if !ok {
        return Err(ModelFileError::BadPath(crate::input::excerpt(&file.path)));
    }
    Ok(root.join(rel))
}

/// Reads and checks the file a row names (size, checksum, magic, version), then decodes it.
pub fn read<T: DeserializeOwned>(root: &Path, file: &ModelFile) -> Result<T, ModelFileError> {
    let path = resolve(root, file)?;
    let meta = match std::fs::metadata(&path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(ModelFileError::Missing { path }),
        Err(e) => return Err(ModelFileError::Io { path, source: e }),
    };
    if meta.len() != file.bytes {
        return Err(ModelFileError::Size { path, expected: file.bytes, found: meta.len() });
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(ModelFileError::TooLarge { path, bytes: meta.len() });
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(&path)
        .and_then(|f| f.take(file.bytes.saturating_add(1)).read_to_end(&mut bytes))
        .map_err(io(&path))?;
    if bytes.len() as u64 != file.bytes {
        return Err(ModelFileError::Size { path, expected: file.bytes, found: bytes.len() as u64 });
    }
    if !hex::encode(Sha256::digest(&bytes)).eq_ignore_ascii_case(&file.sha256) {
        return Err(ModelFileError::Checksum { path });
    }
    decode(&bytes, &path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct Toy {
        name: String,
        weights: Vec<f32>,
        gamma: f64,
    }

    fn toy() -> Toy {
        Toy {
            name: "toy".into(),
            weights: (0..5000)
                .map(|i| (i as f32 * 0.37).sin() * 1e-3)
                .chain([f32::MIN_POSITIVE, -0.0])
                .collect(),
            gamma: 1.0 / 3.0,
        }
    }

    #[test]
    fn a_model_file_round_trips_bit_for_bit_and_is_named_by_its_checksum() {
        let dir = tempfile::tempdir().unwrap();
        let file = write(dir.path(), "toy", &toy()).unwrap();
        assert!(file.path.starts_with("models/toy-") && file.path.ends_with(".gdbm"), "{}", file.path);
        assert_eq!(&file.sha256[..16], &file.path["models/toy-".len().."models/toy-".len() + 16]);
        let back: Toy = read(dir.path(), &file).unwrap();
        assert_eq!(back.name, "toy");
        assert_eq!(back.gamma.to_bits(), toy().gamma.to_bits());
        assert!(back.weights.iter().zip(&toy().weights).all(|(a, b)| a.to_bits() == b.to_bits()));
        // no temporary left behind
        let names: Vec<_> =
            std::fs::read_dir(dir.path().join(MODELS_DIR)).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn damaged_missing_foreign_and_newer_files_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let file = write(dir.path(), "toy", &toy()).unwrap();
        let path = dir.path().join(&file.path);
        let good = std::fs::read(&path).unwrap();

        // one flipped byte: same size, checksum differs
        let mut bad = good.clone();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        std::fs::write(&path, &bad).unwrap();
        let e = read::<Toy>(dir.path(), &file).unwrap_err();
        assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
        assert!(e.to_string().contains(&file.path), "{e}");

        // truncated
        std::fs::write(&path, &good[..good.len() / 2]).unwrap();
        let e = read::<Toy>(dir.path(), &file).unwrap_err();
        assert!(matches!(e, ModelFileError::Size { .. }), "{e}");

        // missing
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(read::<Toy>(dir.path(), &file), Err(ModelFileError::Missing { .. })));

        // a path out of models/ is refused before anything is opened
        for p in ["../graspdb.sqlite", "/etc/passwd", "models/../x", "models/a/b", "sessions/x.gdbm"] {
            let f = ModelFile { path: p.into(), ..file.clone() };
            assert!(matches!(read::<Toy>(dir.path(), &f), Err(ModelFileError::BadPath(_))), "{p}");
        }

        // foreign bytes and a newer version, checked on the bytes themselves
        assert!(matches!(
            decode::<Toy>(b"{\"json\": true}xxxxxxxxxxxx", &path),
            Err(ModelFileError::NotAModelFile { .. })
        ));
        let mut newer = good.clone();
        newer[16..20].copy_from_slice(&3u32.to_le_bytes());
        let e = decode::<Toy>(&newer, &path).unwrap_err().to_string();
        assert!(e.contains("format 3") && e.contains("upgrade graspdb") && e.contains("train"), "{e}");
        let mut older = good.clone();
        older[16..20].copy_from_slice(&1u32.to_le_bytes());
        assert!(matches!(decode::<Toy>(&older, &path), Err(ModelFileError::Unknown { .. })));
        // a valid container whose content is another type
        assert!(matches!(decode::<Vec<String>>(&good, &path), Err(ModelFileError::Decode { .. })));
        // a zstd frame cut short
        assert!(matches!(decode::<Toy>(&good[..good.len() - 8], &path), Err(ModelFileError::Decode { .. })));
    }
}
