use std::fmt;
use std::sync::Arc;

/// Where a node was written: a file (or a command-line argument) and a 1-based line and column.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Origin {
    pub source: Arc<str>,
    pub line: u32,
    pub column: u32,
}

impl Origin {
    pub fn new(source: &Arc<str>, line: u32, column: u32) -> Self {
        Origin {
            source: Arc::clone(source),
            line,
            column,
        }
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.source, self.line, self.column)
    }
}

/// An error in an experiment file or a `--set` argument.
///
/// Displayed as `file:line:column: key.path: message`, the form editors and terminals turn into
/// a link, followed by an optional note (a did-you-mean, an include chain).
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    pub message: String,
    pub origin: Option<Origin>,
    /// Dotted key path of the offending value; empty for the document root.
    pub path: String,
    pub note: Option<String>,
}

impl SpecError {
    pub fn new(message: impl Into<String>) -> Self {
        SpecError {
            message: message.into(),
            origin: None,
            path: String::new(),
            note: None,
        }
    }

    /// Sets the location unless a deeper one is already known.
    pub fn at(mut self, origin: Origin) -> Self {
        if self.origin.is_none() {
            self.origin = Some(origin);
        }
        self
    }

    /// Sets the key path unless a deeper one is already known.
    pub fn in_path(mut self, path: &str) -> Self {
        if self.path.is_empty() {
            self.path = path.to_string();
        }
        self
    }

    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        if self.note.is_none() {
            self.note = Some(note.into());
        }
        self
    }
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(origin) = &self.origin {
            write!(f, "{origin}: ")?;
        }
        if !self.path.is_empty() {
            write!(f, "{}: ", self.path)?;
        }
        f.write_str(&self.message)?;
        if let Some(note) = &self.note {
            write!(f, "\n  note: {note}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecError {}

impl serde::de::Error for SpecError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        SpecError::new(msg.to_string())
    }

    fn unknown_field(field: &str, expected: &'static [&'static str]) -> Self {
        unknown_name("key", field, expected)
    }

    fn unknown_variant(variant: &str, expected: &'static [&'static str]) -> Self {
        unknown_name("value", variant, expected)
    }
}

fn unknown_name(what: &str, name: &str, expected: &[&str]) -> SpecError {
    let mut err = SpecError::new(format!(
        "unknown {what} `{name}`, expected {}",
        one_of(expected)
    ));
    if let Some(best) = did_you_mean(name, expected.iter().copied()) {
        err = err.with_note(format!("did you mean `{best}`?"));
    }
    err
}

fn one_of(expected: &[&str]) -> String {
    match expected {
        [] => "none".to_string(),
        [one] => format!("`{one}`"),
        _ => format!(
            "one of {}",
            expected
                .iter()
                .map(|e| format!("`{e}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Suggestions share the engine's measure (its targets' did-you-mean), so that a misspelt
/// key and a misspelt target are answered alike.
pub use crate::engine::did_you_mean;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_field_message_lists_the_keys_and_a_suggestion() {
        let err = <SpecError as serde::de::Error>::unknown_field("seeed", &["seed", "name"]);
        assert_eq!(
            err.message,
            "unknown key `seeed`, expected one of `seed`, `name`"
        );
        assert_eq!(err.note.as_deref(), Some("did you mean `seed`?"));
    }
}
