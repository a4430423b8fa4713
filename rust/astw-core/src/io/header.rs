//! The `%` text header of DAT and RAW files: format, sensor geometry, where the data starts.

use super::DecodeError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Dat,
    Evt2,
    Evt3,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Dat => "dat",
            Format::Evt2 => "evt2",
            Format::Evt3 => "evt3",
        }
    }

    /// The name a header gives the format.
    pub fn title(self) -> &'static str {
        match self {
            Format::Dat => "DAT",
            Format::Evt2 => "EVT 2.0",
            Format::Evt3 => "EVT 3.0",
        }
    }

    pub fn parse(name: &str) -> Option<Format> {
        match name.to_ascii_lowercase().replace(['.', ' ', '_'], "").as_str() {
            "dat" => Some(Format::Dat),
            "evt2" | "evt20" => Some(Format::Evt2),
            "evt3" | "evt30" => Some(Format::Evt3),
            _ => None,
        }
    }
}

/// What a file's header says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    pub format: Option<Format>,
    /// An event format a line names that astw does not decode (`% evt 2.1`), as named.
    pub unsupported: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// Byte position of the first event word.
    pub data_offset: u64,
    /// The header's lines, without the leading `% `.
    pub lines: Vec<String>,
}

/// Sensors known by their plugin or integrator names, for headers without a geometry line
/// (the Metavision SDK's own table of camera generations).
const KNOWN_SENSORS: &[(&str, u32, u32)] = &[
    ("gen41", 1280, 720),
    ("gen4", 1280, 720),
    ("imx636", 1280, 720),
    ("imx646", 1280, 720),
    ("genx320", 320, 320),
    ("gen31", 640, 480),
    ("gen3", 640, 480),
    ("atis", 304, 240),
];

fn number(text: &str) -> Option<u32> {
    text.trim().parse().ok()
}

/// Parses the `% ` lines at the start of `bytes` (the header must fit in them); for DAT files
/// also the two bytes (event type, event size) that follow. A header line starts with `%` and
/// a space, as Prophesee's readers have it (OpenEB, psee_loader): a header without `% end`
/// may be followed by a word whose first byte is `%`.
pub fn parse_header(bytes: &[u8], path: &str) -> Result<Header, DecodeError> {
    let mut offset = 0usize;
    let mut lines = Vec::new();
    while bytes[offset..].starts_with(b"% ") {
        let end = match bytes[offset..].iter().position(|&b| b == b'\n') {
            Some(end) => offset + end,
            None => {
                return Err(DecodeError::Corrupt {
                    path: path.to_string(),
                    offset: offset as u64,
                    message: format!(
                        "header line without an end in the first {} bytes (a Prophesee header line \
                         ends with a newline, and the header fits in 1 MiB)",
                        bytes.len()
                    ),
                })
            }
        };
        let line = String::from_utf8_lossy(&bytes[offset + 1..end]).trim().to_string();
        offset = end + 1;
        let done = line == "end";
        lines.push(line);
        if done {
            break;
        }
    }
    let mut header =
        Header { format: None, unsupported: None, width: None, height: None, data_offset: offset as u64, lines };
    for line in header.lines.clone() {
        let lower = line.to_ascii_lowercase();
        let (key, rest) = lower.split_once(char::is_whitespace).unwrap_or((lower.as_str(), ""));
        match key {
            "evt" if !rest.trim().is_empty() => match Format::parse(&format!("evt{}", rest.trim())) {
                Some(format) => header.format = Some(format),
                None => header.unsupported = Some(format!("EVT {}", rest.trim())),
            },
            "width" => header.width = number(rest),
            "height" => header.height = number(rest),
            "geometry" => {
                if let Some((w, h)) = rest.trim().split_once('x') {
                    header.width = number(w);
                    header.height = number(h);
                }
            }
            // "% format EVT3;height=720;width=1280"
            "format" => {
                for part in rest.split(';') {
                    let part = part.trim();
                    if let Some(value) = part.strip_prefix("width=") {
                        header.width = number(value);
                    } else if let Some(value) = part.strip_prefix("height=") {
                        header.height = number(value);
                    } else if let Some(format) = Format::parse(part) {
                        header.format = Some(format);
                    } else if !part.is_empty() && !part.contains('=') {
                        header.unsupported = Some(part.to_ascii_uppercase());
                    }
                }
            }
            _ => {}
        }
        if lower.contains("event2d") || lower.contains("eventcd") || lower.starts_with("data file containing") {
            header.format.get_or_insert(Format::Dat);
        }
    }
    for (name, key) in [("width", "width"), ("height", "height"), ("geometry", "geometry")] {
        // A size the header states but no sensor has is a corrupt header, not a missing size.
        let stated = header.lines.iter().find_map(|line| {
            let lower = line.to_ascii_lowercase();
            let (first, rest) = lower.split_once(char::is_whitespace)?;
            (first == key).then(|| rest.trim().to_string())
        });
        let Some(stated) = stated else { continue };
        let parts: Vec<&str> = if key == "geometry" { stated.split('x').collect() } else { vec![stated.as_str()] };
        for part in parts {
            let part = part.trim();
            if !part.is_empty() && part.bytes().all(|b| b.is_ascii_digit()) && !matches!(number(part), Some(1..=65535))
            {
                return Err(DecodeError::Corrupt {
                    path: path.to_string(),
                    offset: 0,
                    message: format!("the header's {name} {part} is outside 1..65535 pixels"),
                });
            }
        }
    }
    if header.width.is_none() || header.height.is_none() {
        let names = header.lines.iter().filter(|line| {
            let lower = line.to_ascii_lowercase();
            lower.starts_with("plugin_name") || lower.starts_with("integrator_name") || lower.starts_with("camera")
        });
        'found: for line in names {
            let lower = line.to_ascii_lowercase().replace('.', "");
            for &(name, width, height) in KNOWN_SENSORS {
                if lower.contains(name) {
                    header.width.get_or_insert(width);
                    header.height.get_or_insert(height);
                    break 'found;
                }
            }
        }
    }
    Ok(header)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_from_lines_and_plugins() {
        let raw = b"% evt 3.0\n% plugin_name hal_plugin_gen41_evk3\n\x00\x01";
        let header = parse_header(raw, "x.raw").unwrap();
        assert_eq!((header.format, header.width, header.height), (Some(Format::Evt3), Some(1280), Some(720)));
        assert_eq!(header.data_offset, 46);
        let raw = b"% format EVT2;height=480;width=640\n% geometry 320x240\n";
        let header = parse_header(raw, "x.raw").unwrap();
        assert_eq!((header.format, header.width, header.height), (Some(Format::Evt2), Some(320), Some(240)));
        let dat = b"% Data file containing N9Chronocam7Event2dE events.\n% Height 100\n% Width 120\n\x00\x08";
        let header = parse_header(dat, "x.dat").unwrap();
        assert_eq!((header.format, header.width, header.height), (Some(Format::Dat), Some(120), Some(100)));
        assert!(parse_header(b"% unterminated", "x").is_err());
    }

    /// Headers written without `% end` (older Metavision recordings) run straight into the
    /// data, whose first byte may be `%`: it was read as a header line up to the next newline.
    #[test]
    fn a_first_word_beginning_with_a_percent_sign_is_data() {
        let raw = b"% evt 2.0\n% geometry 64x48\n%\x00\x00\x80 more\n";
        let header = parse_header(raw, "x.raw").unwrap();
        assert_eq!((header.lines.len(), header.data_offset), (2, 27));
        assert_eq!(parse_header(b"% evt 3.0\n% end\n% ", "x.raw").unwrap().data_offset, 16);
    }

    /// Prophesee's other formats are named, so that a reader can refuse them by name.
    #[test]
    fn formats_astw_does_not_decode_are_named_as_the_header_names_them() {
        for (raw, named) in
            [(&b"% evt 2.1\n% geometry 640x480\n"[..], "EVT 2.1"), (b"% format EVT21;height=720;width=1280\n", "EVT21")]
        {
            let header = parse_header(raw, "x.raw").unwrap();
            assert_eq!((header.format, header.unsupported.as_deref()), (None, Some(named)));
        }
        let header = parse_header(b"% evt 3.0\n% format EVT3;height=720;width=1280\n", "x.raw").unwrap();
        assert_eq!((header.format, header.unsupported), (Some(Format::Evt3), None));
    }
}
