//! Writes a simulated walk to a ROS 2 bag with rendering and writing overlapped: the simulator
//! renders message k+1 (rayon across rows) while a writer thread encodes and zstd-compresses
//! message k. One producer, one consumer and a bounded queue, so the bag's bytes are the same
//! whatever the thread scheduling, and at most [`QUEUE_MESSAGES`] rendered frames wait in memory.

use std::sync::mpsc::sync_channel;

use super::simulator::Simulator;
use crate::error::{Result, SensorError};
use crate::frames::SensorMessage;
use crate::log::BagWriter;
use crate::source::FrameSource;

/// Rendered messages that may wait for the writer thread (bounds the memory: ~1 MB each).
pub const QUEUE_MESSAGES: usize = 4;

/// Renders every remaining message of `sim` into `bag` and finishes it (the bag appears at its
/// path only then); `progress` is called with the number of messages written so far. Returns
/// the number of messages written.
pub fn write_log(sim: &mut Simulator, bag: BagWriter, mut progress: impl FnMut(u64)) -> Result<u64> {
    let (tx, rx) = sync_channel::<SensorMessage>(QUEUE_MESSAGES);
    let writer = std::thread::Builder::new()
        .name("bag-writer".into())
        .spawn(move || -> Result<(BagWriter, u64)> {
            let mut bag = bag;
            let mut n = 0u64;
            for msg in rx {
                bag.write(&msg)?;
                n += 1;
            }
            Ok((bag, n))
        })
        .map_err(|e| SensorError::BadMessage { what: "bag writer thread".into(), reason: e.to_string() })?;
    let mut sent = 0u64;
    let mut render_error = None;
    while let Some(msg) = sim.next_message() {
        match msg {
            Ok(m) => {
                if tx.send(m).is_err() {
                    break; // the writer stopped on an error, reported below
                }
                sent += 1;
                progress(sent);
            }
            Err(e) => {
                render_error = Some(e);
                break;
            }
        }
    }
    drop(tx);
    let joined = writer.join().map_err(|_| SensorError::BadMessage { what: "bag writer thread".into(), reason: "panicked".into() })?;
    let (bag, n) = joined?;
    if let Some(e) = render_error {
        return Err(e);
    }
    bag.finish()?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::Topics;
    use crate::sim::SimConfig;

    #[test]
    fn pipelined_bag_is_the_same_as_a_sequential_one() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cfg = SimConfig { frames: 3, seed: 4, ..SimConfig::default() };
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        let mut sim = Simulator::new(cfg.clone()).expect("toilet");
        let mut bag = BagWriter::create(&a, &Topics::default(), 0.01).expect("create");
        while let Some(m) = sim.next_message() {
            bag.write(&m.expect("render")).expect("write");
        }
        bag.finish().expect("finish");
        let mut sim = Simulator::new(cfg).expect("toilet");
        let total = sim.remaining() as u64;
        let mut calls = 0;
        let n = write_log(&mut sim, BagWriter::create(&b, &Topics::default(), 0.01).expect("create"), |_| calls += 1).expect("write_log");
        assert_eq!((n, calls, sim.remaining()), (total, total, 0));
        assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    }
}
