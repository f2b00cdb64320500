//! What closing the hand at a grasp found: the pads' width and quality, or why it does not
//! hold the part.

/// A hand closed on the part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closure {
    /// The distance between the closed finger pads (m).
    pub width: f64,
    /// Ferrari-Canny L1 of the two contacts.
    pub quality: f64,
}

/// Why the hand, closed at a grasp, does not hold the part.
#[derive(Clone, Debug, PartialEq)]
pub enum CloseFailure {
    /// The open hand, swept along its approach to the grasp, meets the part or the scene:
    /// every box of the hand that does, with the first body it meets.
    OpenHandCollision { hits: Vec<HandHit> },
    /// A finger pad closes without touching the part.
    PadMisses { finger: &'static str },
    /// The pads close to less than the contact distance: nothing between them.
    NothingBetween { width_m: f64 },
    /// The two contacts are not in force closure at the friction.
    NoForceClosure { friction: f64 },
    /// The closing fingers pass through the table or a fixture.
    ClosingHitsScene,
}

impl CloseFailure {
    /// The failure without its numbers, to count alike failures by: "open hand hits table",
    /// "no force closure", ...
    pub fn cause(&self) -> String {
        match self {
            CloseFailure::OpenHandCollision { hits } => {
                let mut obstacles: Vec<&str> = hits.iter().map(|h| h.obstacle.as_str()).collect();
                obstacles.sort_unstable();
                obstacles.dedup();
                format!("open hand hits {}", obstacles.join(" and "))
            }
            CloseFailure::PadMisses { .. } => "a pad misses the part".to_string(),
            CloseFailure::NothingBetween { .. } => "nothing between the pads".to_string(),
            CloseFailure::NoForceClosure { .. } => "no force closure".to_string(),
            CloseFailure::ClosingHitsScene => "closing fingers hit the scene".to_string(),
        }
    }
}

/// A box of the open hand and the first body it meets.
#[derive(Clone, Debug, PartialEq)]
pub struct HandHit {
    pub hand: &'static str,
    pub obstacle: String,
}

impl std::fmt::Display for CloseFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CloseFailure::OpenHandCollision { hits } => {
                let pairs: Vec<String> = hits
                    .iter()
                    .map(|h| format!("{} - {}", h.hand, h.obstacle))
                    .collect();
                write!(f, "open hand in collision: {}", pairs.join(", "))
            }
            CloseFailure::PadMisses { finger } => {
                write!(f, "the {finger} pad closes without touching the part")
            }
            CloseFailure::NothingBetween { width_m } => write!(
                f,
                "the fingers close to {:.1} mm: nothing between them",
                width_m * 1000.0
            ),
            CloseFailure::NoForceClosure { friction } => {
                write!(f, "no force closure at friction {friction}")
            }
            CloseFailure::ClosingHitsScene => write!(f, "the closing fingers hit the scene"),
        }
    }
}
