//! nuPlan tokens: raw BLOBs (8 bytes by convention, 4 in the devkit's test DB), shown as hex.

use std::fmt;

/// A nuPlan token: raw bytes of any length, displayed as lowercase hex.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Token(pub Vec<u8>);

impl Token {
    /// Lowercase hex form, as the devkit prints tokens.
    pub fn hex(&self) -> String {
        hex::encode(&self.0)
    }

    /// Parses a hex string (any even length).
    pub fn from_hex(s: &str) -> Option<Self> {
        hex::decode(s).ok().map(Token)
    }
}

impl fmt::Display for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.hex())
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Token({})", self.hex())
    }
}
