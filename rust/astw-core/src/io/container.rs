//! Which library decodes a file, from its first bytes (magic numbers, a Prophesee `%` header),
//! then its extension; and the formats astw does not read, named by their first bytes.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::DecodeError;

/// Who decodes a file: the Rust decoders (DAT, EVT 2.0, EVT 3.0, told apart by the header)
/// or another library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Container {
    Prophesee,
    Hdf5,
    Aedat4,
    Npy,
}

impl Container {
    pub fn name(self) -> &'static str {
        match self {
            Container::Prophesee => "prophesee",
            Container::Hdf5 => "hdf5",
            Container::Aedat4 => "aedat4",
            Container::Npy => "npy",
        }
    }

    /// The file's kind, as a sentence names it.
    pub fn title(self) -> &'static str {
        match self {
            Container::Prophesee => "a Prophesee file",
            Container::Hdf5 => "an HDF5 file",
            Container::Aedat4 => "an AEDAT4 file",
            Container::Npy => "a .npy array",
        }
    }
}

/// What the first bytes of a file say it is: a container astw reads, or why it reads none
/// (a format it does not read, named so that the refusal says what the file is).
pub(crate) fn by_first_bytes(head: &[u8]) -> Option<Result<Container, &'static str>> {
    match () {
        _ if head.starts_with(b"\x93NUMPY") => Some(Ok(Container::Npy)),
        _ if head.starts_with(b"\x89HDF\r\n\x1a\n") => Some(Ok(Container::Hdf5)),
        _ if head.starts_with(b"#!AER-DAT4") => Some(Ok(Container::Aedat4)),
        _ if head.starts_with(b"#!AER-DAT") => {
            Some(Err("it is an AEDAT 2 or 3 file (jAER, cAER), and astw reads AEDAT4 only"))
        }
        _ if head.starts_with(b"Event Stream") => Some(Err(
            "it is an Event Stream (.es) file, which astw does not read: read it with faery and pass its events",
        )),
        _ if head.starts_with(b"%") => Some(Ok(Container::Prophesee)),
        _ => None,
    }
}

/// The recording at `file_path` (`path` as messages show it), open for reading; refused
/// unless a regular file.
pub(super) fn open(file_path: &Path, path: &str) -> Result<File, DecodeError> {
    let io = |source| DecodeError::Io { path: path.to_string(), source };
    // Asked before opening: opening a pipe waits, for ever, until something writes to it.
    let kind = std::fs::metadata(file_path).map_err(io)?.file_type();
    if kind.is_file() {
        return File::open(file_path).map_err(io);
    }
    let why = if kind.is_dir() {
        "a folder, not a file; give a recording in it"
    } else if is_pipe(kind) {
        "a pipe, not a file; astw reads recordings from files (save the stream to one first)"
    } else {
        "a device or a socket, not a file; astw reads recordings from files (save the stream to one first)"
    };
    Err(DecodeError::NotAFile { path: path.to_string(), why })
}

#[cfg(unix)]
fn is_pipe(kind: std::fs::FileType) -> bool {
    std::os::unix::fs::FileTypeExt::is_fifo(&kind)
}

#[cfg(not(unix))]
fn is_pipe(_: std::fs::FileType) -> bool {
    false
}

/// The container of the file at `path`: from its first bytes (magic numbers, a Prophesee
/// `%` header), then its extension.
///
/// ```
/// let path = std::env::temp_dir().join("astw-detect-doc.npy");
/// std::fs::write(&path, b"\x93NUMPY rest").unwrap();
/// assert_eq!(astw_core::io::detect(path.to_str().unwrap()).unwrap(), astw_core::io::Container::Npy);
/// ```
pub fn detect(file_path: impl AsRef<Path>) -> Result<Container, DecodeError> {
    let file_path = file_path.as_ref();
    let shown = file_path.to_string_lossy();
    let path: &str = &shown;
    let io = |source| DecodeError::Io { path: path.to_string(), source };
    let mut head = Vec::with_capacity(16);
    open(file_path, path)?.take(16).read_to_end(&mut head).map_err(io)?;
    let extension = file_path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match by_first_bytes(&head) {
        Some(Ok(container)) => Ok(container),
        Some(Err(what)) => Err(DecodeError::Unread { path: path.to_string(), what }),
        None => match extension.as_str() {
            "dat" | "raw" => Ok(Container::Prophesee),
            "h5" | "hdf5" => Ok(Container::Hdf5),
            "aedat4" => Ok(Container::Aedat4),
            "npy" => Ok(Container::Npy),
            _ => Err(DecodeError::UnknownFormat {
                path: path.to_string(),
                reason: "neither its first bytes nor its extension name an event file format".into(),
            }),
        },
    }
}
