//! Surfacing state machine: submerged → surfaced → surfaced with a good fix.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceState {
    /// No depth information yet.
    Unknown,
    Submerged,
    /// At the surface, GPS not (yet) good enough.
    Surfaced,
    /// At the surface with a fix that passed every gate for the dwell time.
    SurfacedGoodFix,
}
