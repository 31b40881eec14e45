//! The harness's error: one line saying what went wrong and an optional hint what to do.

use std::fmt;

/// A failed command line or run. `main` prints `harness: error: <message>` and, on a second
/// line, `hint: <hint>`; never the whole usage text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    /// What went wrong (one line).
    pub message: String,
    /// What to try instead, if the harness knows.
    pub hint: Option<String>,
}

impl Error {
    /// An error with a hint.
    pub fn with_hint(message: impl Into<String>, hint: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            hint: Some(hint.into()),
        }
    }
}

impl From<String> for Error {
    fn from(message: String) -> Self {
        Self {
            message,
            hint: None,
        }
    }
}

impl From<&str> for Error {
    fn from(message: &str) -> Self {
        message.to_owned().into()
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "harness: error: {}", self.message)?;
        if let Some(hint) = &self.hint {
            write!(f, "\nhint: {hint}")?;
        }
        Ok(())
    }
}
