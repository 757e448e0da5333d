//! What a refused command broke.

/// Which limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitKind {
    Position,
    Velocity,
    Acceleration,
    Jerk,
}

/// The first broken limit of a command (joints are numbered from 1 in messages, as in the
/// datasheet; `joint` holds the index from 0).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("joint {} value {value} is not finite", joint + 1)]
    NotFinite { joint: usize, value: f64 },
    #[error("joint {} {kind:?} {value:.6} exceeds its limit {limit:.6}", joint + 1)]
    Exceeds {
        joint: usize,
        kind: LimitKind,
        value: f64,
        /// The bound crossed (for a position the nearer end of the range, signed).
        limit: f64,
    },
    #[error(
        "joint {} could not be stopped from this command without {kind:?} reaching {value:.6} (limit {limit:.6})",
        joint + 1
    )]
    CannotStop {
        joint: usize,
        kind: LimitKind,
        value: f64,
        limit: f64,
    },
    #[error("joint {} would need more than {cycles} cycles to stop", joint + 1)]
    StopTooLong { joint: usize, cycles: usize },
}
