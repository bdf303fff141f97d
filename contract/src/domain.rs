//! Domains: independent instances of the process set on one machine.
//!
//! Every process takes `--domain NAME`. The name becomes part of iceoryx2's
//! `global.prefix`, so two domains share no shared-memory segment, no service
//! and no node list. Parallel tests each use their own domain.

use core::fmt;
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

/// A validated domain name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

/// Why a domain name was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DomainError {
    /// The name is empty or longer than [`Domain::MAX_LEN`] characters.
    Length {
        /// The offending name.
        name: String,
    },
    /// The name has a character outside `[A-Za-z0-9_-]`.
    Character {
        /// The offending name.
        name: String,
        /// The first character that is not allowed.
        ch: char,
    },
}

impl fmt::Display for DomainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DomainError::Length { name } => write!(
                f,
                "--domain {name:?}: length {} is outside the allowed 1..={} characters",
                name.len(),
                Domain::MAX_LEN
            ),
            DomainError::Character { name, ch } => write!(
                f,
                "--domain {name:?}: character {ch:?} is not allowed (allowed: A-Z a-z 0-9 _ -)"
            ),
        }
    }
}

impl std::error::Error for DomainError {}

impl Domain {
    /// Longest allowed domain name.
    pub const MAX_LEN: usize = 48;

    /// The domain used when `--domain` is not given.
    pub fn default_domain() -> Self {
        Domain { name: "default".into() }
    }

    /// Validates a domain name.
    pub fn new(name: &str) -> Result<Self, DomainError> {
        if name.is_empty() || name.len() > Self::MAX_LEN {
            return Err(DomainError::Length { name: name.into() });
        }
        if let Some(ch) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(DomainError::Character { name: name.into(), ch });
        }
        Ok(Domain { name: name.into() })
    }

    /// The domain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 file prefix of this domain: `poke_<name>_`.
    pub fn prefix(&self) -> String {
        format!("poke_{}_", self.name)
    }

    /// An iceoryx2 configuration whose `global.prefix` isolates this domain.
    pub fn config(&self) -> Config {
        let mut config = Config::default();
        // The name was validated to [A-Za-z0-9_-], which FileName accepts.
        config.global.prefix = FileName::new(self.prefix().as_bytes())
            .expect("validated domain names are valid file names");
        // Processes of a set start together and open the same services at
        // once; on a loaded machine the creator can need more than
        // iceoryx2's default 1 s, and the others must wait for it.
        config.global.creation_timeout = core::time::Duration::from_nanos(crate::timing::SERVICE_CREATION_TIMEOUT_NS);
        config
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_domain_names_with_the_offending_character() {
        assert!(Domain::new("test_1-a").is_ok());
        let err = Domain::new("a/b").unwrap_err();
        assert_eq!(err, DomainError::Character { name: "a/b".into(), ch: '/' });
        assert!(err.to_string().contains("'/'"));
        assert!(matches!(Domain::new(""), Err(DomainError::Length { .. })));
        assert!(matches!(Domain::new(&"x".repeat(49)), Err(DomainError::Length { .. })));
    }

    #[test]
    fn domains_have_distinct_prefixes() {
        let a = Domain::new("a").unwrap().config();
        let b = Domain::new("b").unwrap().config();
        assert_ne!(a.global.prefix, b.global.prefix);
    }
}

/// Files of `domain` that iceoryx2 left in /dev/shm and its root directory
/// (empty after a clean shutdown).
pub fn leftovers(domain: &Domain) -> Vec<std::path::PathBuf> {
    let prefix = domain.prefix();
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    found.push(e.path());
                }
            }
        }
    }
    found
}
