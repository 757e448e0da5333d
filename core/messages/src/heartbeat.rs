//! Liveness of the supervisor: the launcher publishes a heartbeat, and the executive stops the
//! arm within limits when it falls silent (the peer that would report a failure is gone).

use iceoryx2::prelude::ZeroCopySend;

use crate::fixed_string::FixedString;
use crate::placement::placement_from_default;

/// One heartbeat of a supervising process.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct Heartbeat {
    /// CLOCK_MONOTONIC, ns.
    pub time_ns: u64,
    pub sequence: u64,
    /// Operating-system process id of the sender.
    pub pid: u32,
    /// Which process beats, e.g. "orl-run".
    pub process: FixedString<32>,
}

placement_from_default!(Heartbeat);

impl crate::layout::RawPayload for Heartbeat {
    fn check_enums(_: &[u8]) -> Result<(), crate::layout::LayoutError> {
        Ok(())
    }
}
