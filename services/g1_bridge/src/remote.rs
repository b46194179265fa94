//! The G1 wireless remote as carried in `LowState_.wireless_remote`.
//!
//! Layout per Unitree's G1 developer documentation ("Remote Control Data", `xRockerBtnDataStruct`): 2 header bytes,
//! then a little-endian `uint16` of button bits (`xKeySwitchUnion`), then the stick floats. Bit order, LSB first:
//! R1, L1, start, select, R2, L2, F1, F2, A, B, X, Y, up, right, down, left.

use serde::{Deserialize, Serialize};

/// Button names in bit order (bit 0 first).
pub const BUTTON_NAMES: [&str; 16] = [
    "R1", "L1", "start", "select", "R2", "L2", "F1", "F2", "A", "B", "X", "Y", "up", "right",
    "down", "left",
];

/// The button word from the 40-byte remote blob.
pub fn buttons(remote: &[u8; 40]) -> u16 {
    u16::from_le_bytes([remote[2], remote[3]])
}

/// Writes a button word into a remote blob (the inverse of [`buttons`]; used by tests and simulators).
pub fn set_buttons(remote: &mut [u8; 40], bits: u16) {
    remote[2..4].copy_from_slice(&bits.to_le_bytes());
}

/// A set of buttons pressed together, configured by name (e.g. `["L2", "B"]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "Vec<String>", into = "Vec<String>")]
pub struct Combo(pub u16);

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ComboError {
    #[error("unknown remote button {0:?} (known: R1 L1 start select R2 L2 F1 F2 A B X Y up right down left)")]
    Unknown(String),
    #[error("a button combination must name at least one button")]
    Empty,
}

impl Combo {
    /// Parses button names (case-sensitive, as in Unitree's documentation).
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, ComboError> {
        if names.is_empty() {
            return Err(ComboError::Empty);
        }
        let mut bits = 0u16;
        for n in names {
            let i = BUTTON_NAMES
                .iter()
                .position(|b| *b == n.as_ref())
                .ok_or_else(|| ComboError::Unknown(n.as_ref().to_string()))?;
            bits |= 1 << i;
        }
        Ok(Self(bits))
    }
    /// All buttons of the combination are held.
    pub fn held(self, buttons: u16) -> bool {
        self.0 != 0 && buttons & self.0 == self.0
    }
    /// None of the combination's buttons is held.
    pub fn released(self, buttons: u16) -> bool {
        buttons & self.0 == 0
    }
    pub fn names(self) -> Vec<String> {
        (0..16)
            .filter(|i| self.0 & (1 << i) != 0)
            .map(|i| BUTTON_NAMES[i].to_string())
            .collect()
    }
}

impl TryFrom<Vec<String>> for Combo {
    type Error = ComboError;
    fn try_from(v: Vec<String>) -> Result<Self, Self::Error> {
        Self::from_names(&v)
    }
}

impl From<Combo> for Vec<String> {
    fn from(c: Combo) -> Self {
        c.names()
    }
}
