//! A history reader of a latest-value topic sees every value in order while it keeps within `HISTORY` of the
//! writer, counts exactly what was overwritten beyond that, and follows a restarted writer.

use ipc_schemas::{source, RobotState};
use kino_bus::{Bus, HISTORY};

fn root(tag: &str) -> String {
    format!("t-bus-hist-{tag}-{}", std::process::id())
}

fn publish(p: &mut kino_bus::Publisher<RobotState>, n: u64) {
    for i in 0..n {
        let s = RobotState {
            tick: i,
            ..Default::default()
        };
        p.publish(&s).unwrap();
    }
}

#[test]
fn a_history_reader_gets_every_value_in_order_even_when_it_polls_rarely() {
    let bus = Bus::new(&root("order"), "t", source::TEST).unwrap();
    let mut w = bus.publisher::<RobotState>().unwrap();
    let mut r = bus.history_subscriber::<RobotState>().unwrap();
    let mut latest_only = bus.subscriber::<RobotState>().unwrap();
    let mut expect = 1u64;
    for burst in [1u64, 7, 300, HISTORY - 1, 2] {
        publish(&mut w, burst);
        assert!(latest_only.poll());
        while let Some(v) = r.next().unwrap() {
            assert_eq!(v.header.seq, expect);
            expect += 1;
        }
        assert_eq!(expect, w.last_seq() + 1, "after a burst of {burst}");
    }
    assert_eq!(r.gaps(), 0);
    // The latest-value reader saw only the last of each burst.
    assert!(latest_only.gaps() > 1000);
}

#[test]
fn a_history_reader_that_falls_too_far_behind_counts_exactly_what_it_lost() {
    let bus = Bus::new(&root("lost"), "t", source::TEST).unwrap();
    let mut w = bus.publisher::<RobotState>().unwrap();
    let mut r = bus.history_subscriber::<RobotState>().unwrap();
    publish(&mut w, 10);
    assert_eq!(r.next().unwrap().unwrap().header.seq, 1);
    publish(&mut w, 3 * HISTORY);
    let mut got = Vec::new();
    while let Some(v) = r.next().unwrap() {
        got.push(v.header.seq);
    }
    let head = w.last_seq();
    // The oldest HISTORY values are still there, in order; everything older counts as lost.
    assert_eq!(got.len() as u64, HISTORY);
    assert_eq!(*got.last().unwrap(), head);
    assert!(got.windows(2).all(|p| p[1] == p[0] + 1));
    assert_eq!(1 + r.gaps() + got.len() as u64, head);
}

#[test]
fn a_history_reader_starts_with_what_was_published_before_it_and_follows_a_restarted_writer() {
    let r_name = root("restart");
    let bus = Bus::new(&r_name, "t", source::TEST).unwrap();
    let mut w = bus.publisher::<RobotState>().unwrap();
    publish(&mut w, 5);
    let mut r = bus.history_subscriber::<RobotState>().unwrap();
    let seqs: Vec<u64> = std::iter::from_fn(|| r.next().unwrap().map(|v| v.header.seq)).collect();
    assert_eq!(seqs, vec![1, 2, 3, 4, 5]);
    // A new writer (the old one's process restarted) counts from 1 again.
    drop(w);
    let mut w2 = bus.publisher::<RobotState>().unwrap();
    publish(&mut w2, 3);
    let seqs: Vec<u64> = std::iter::from_fn(|| r.next().unwrap().map(|v| v.header.seq)).collect();
    assert_eq!(seqs.last(), Some(&3));
    assert!(!seqs.is_empty());
}
