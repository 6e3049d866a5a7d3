//! The `FrameSource` protocol: anything that yields the rig's messages in time order (an MCAP
//! bag, a dataset folder, the simulator, a vector in a test).

use crate::error::Result;
use crate::frames::SensorMessage;

/// A stream of sensor messages in capture-time order.
pub trait FrameSource: Send {
    /// The next message; `Some(Err(..))` is a message that could not be used (the source goes on
    /// with the next one), `None` is the end of the stream.
    fn next_message(&mut self) -> Option<Result<SensorMessage>>;

    /// Whether part of the log was unreadable (a damaged or cut-off bag), so the data is partial.
    fn is_partial(&self) -> bool {
        false
    }

    /// How many RGB-D frames the source expects to yield, when it knows (e.g. from a bag's
    /// summary); a hint for progress, not a promise.
    fn expected_frames(&self) -> Option<usize> {
        None
    }
}

/// A source over messages held in memory (sorted by stamp on construction; stable for ties).
#[derive(Debug, Default)]
pub struct VecSource {
    messages: std::collections::VecDeque<SensorMessage>,
}

impl VecSource {
    /// A source yielding `messages` in stamp order.
    pub fn new(mut messages: Vec<SensorMessage>) -> Self {
        messages.sort_by_key(|m| m.stamp());
        VecSource { messages: messages.into() }
    }
}

impl FrameSource for VecSource {
    fn next_message(&mut self) -> Option<Result<SensorMessage>> {
        self.messages.pop_front().map(Ok)
    }
}
