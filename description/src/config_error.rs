//! The one error type of every versioned TOML file of poke (descriptions
//! and configurations), and a small loader for such files.

use serde::de::DeserializeOwned;
use std::path::Path;

/// Why a TOML description or configuration file could not be used. `origin`
/// is the file's path (or the origin text given with the TOML text).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{origin}: cannot read: {reason}")]
    Io {
        /// Path of the file.
        origin: String,
        /// The operating system's message.
        reason: String,
    },
    /// The text is not valid TOML for the format (syntax, a missing or
    /// unknown field, a wrong type).
    #[error("{origin}: {reason}")]
    Parse {
        /// File path or origin text.
        origin: String,
        /// The TOML parser's message (it names the line and field).
        reason: String,
    },
    /// The file's `version` is not the one this build reads.
    #[error("{origin}: version = {found}: this build reads version {expected}")]
    Version {
        /// File path or origin text.
        origin: String,
        /// The version found.
        found: u32,
        /// The version this build reads.
        expected: u32,
    },
    /// A field has a value outside its allowed range.
    #[error("{origin}: {field} = {value}: {allowed}")]
    Value {
        /// File path or origin text.
        origin: String,
        /// Path of the field, e.g. `joint[2].max_velocity_deg_s`.
        field: String,
        /// The offending value as written (with its unit).
        value: String,
        /// The allowed range, e.g. `must be > 0`.
        allowed: String,
    },
}

impl ConfigError {
    /// A [`ConfigError::Value`] of `origin`.
    pub fn value(origin: &str, field: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        ConfigError::Value { origin: origin.into(), field: field.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

/// Reads the text of a TOML file; returns it with its origin (the path as text).
pub fn read_toml_text(path: &Path) -> Result<(String, String), ConfigError> {
    let origin = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((text, origin)),
        Err(e) => Err(ConfigError::Io { origin, reason: e.to_string() }),
    }
}

/// Parses TOML text into `T`; `origin` names the text in errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse { origin: origin.into(), reason: e.to_string() })
}

/// Reads and parses a TOML file into `T`.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let (text, origin) = read_toml_text(path)?;
    parse_toml(&text, &origin)
}

/// Checks a file's `version` field against the one this build reads.
pub fn check_version(origin: &str, found: u32, expected: u32) -> Result<(), ConfigError> {
    if found == expected {
        Ok(())
    } else {
        Err(ConfigError::Version { origin: origin.into(), found, expected })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct File {
        version: u32,
        gain: f64,
    }

    #[test]
    fn loads_and_names_the_file_in_every_error() {
        let f: File = parse_toml("version = 2\ngain = 0.5\n", "x.toml").unwrap();
        assert_eq!(f, File { version: 2, gain: 0.5 });
        let e = parse_toml::<File>("version = 2\ngain = 0.5\nbogus = 1\n", "x.toml").unwrap_err();
        assert!(matches!(&e, ConfigError::Parse { origin, reason } if origin == "x.toml" && reason.contains("bogus")), "{e}");
        let e = load_toml::<File>(Path::new("/nonexistent/y.toml")).unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/y.toml: cannot read: "), "{e}");
        assert_eq!(check_version("x.toml", 2, 2), Ok(()));
        assert_eq!(check_version("x.toml", 3, 2).unwrap_err().to_string(), "x.toml: version = 3: this build reads version 2");
        let e = ConfigError::value("x.toml", "gain", "-1 m", "must be > 0");
        assert_eq!(e.to_string(), "x.toml: gain = -1 m: must be > 0");
    }
}
