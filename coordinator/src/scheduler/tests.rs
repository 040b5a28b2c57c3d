use super::*;
use protocol::message::{EvalFailure, EvalReply};
use protocol::{Envelope, Message};

/// A scheduler of run "r", job digest "d" and simulator "sim"; leases of 5 s until
/// evaluation times are known.
fn scheduler() -> Scheduler {
    Scheduler::new("r".into(), "d".into(), "sim".into(), Duration::from_secs(5))
}

fn hello(worker: &str) -> Event {
    hello_with_slots(worker, 1)
}

fn hello_with_slots(worker: &str, slots: u32) -> Event {
    Event::Hello {
        worker: worker.into(),
        hello: Ok(WorkerHello {
            worker_id: worker.into(),
            slots,
            simulator: "sim".into(),
        }),
    }
}

/// Tells the lease clock that evaluations take `took`, often enough for it to know.
fn evaluations_take(s: &mut Scheduler, took: Duration) {
    for _ in 0..8 {
        s.clock.observe(took);
    }
}

fn tasks(n: usize) -> Vec<Task> {
    (0..n)
        .map(|index| Task {
            index,
            genome: vec![index as f64],
            seed: index as u64,
            phase: 0,
        })
        .collect()
}

fn sends(commands: &[Order]) -> Vec<(QueryId, String, Vec<u64>)> {
    commands
        .iter()
        .filter_map(|c| match c {
            Order::Send {
                query,
                worker,
                request,
                ..
            } => Some((
                *query,
                worker.to_string(),
                request.evals.iter().map(|e| e.eval_id).collect(),
            )),
            _ => None,
        })
        .collect()
}

fn answer(
    worker: &str,
    ids: &[u64],
    outcome: impl Fn(u64) -> Result<Score, EvalFailure>,
) -> Vec<u8> {
    answer_taking(worker, ids, outcome, 50)
}

/// An answer whose evaluations took `micros` each.
fn answer_taking(
    worker: &str,
    ids: &[u64],
    outcome: impl Fn(u64) -> Result<Score, EvalFailure>,
    micros: u64,
) -> Vec<u8> {
    let results = ids
        .iter()
        .map(|&eval_id| protocol::message::EvalResult {
            eval_id,
            micros,
            outcome: outcome(eval_id),
        })
        .collect();
    Envelope::encode(&Message::Reply(EvalReply {
        worker_id: worker.into(),
        results,
    }))
    .unwrap()
}

fn score(id: u64) -> Result<Score, EvalFailure> {
    Ok(Score {
        fitness: id as f64,
        exploded: false,
        not_finite: false,
        steps: 1,
    })
}

#[test]
fn short_evaluations_travel_in_batches_split_evenly() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    s.handle(t, hello("b"));
    evaluations_take(&mut s, Duration::from_micros(50));
    let out = s.start_round(t, 0, tasks(50));
    let sent = sends(&out);
    let sizes: Vec<usize> = sent.iter().map(|(_, _, ids)| ids.len()).collect();
    assert_eq!(sizes, vec![25, 25], "{sent:?}");
    assert_ne!(sent[0].1, sent[1].1);
    let mut recorded = 0;
    for (query, worker, ids) in sent {
        let reply = Ok(answer(&worker, &ids, score));
        let out = s.handle(t, Event::Reply { query, reply });
        recorded += out
            .iter()
            .filter(|c| matches!(c, Order::Record { .. }))
            .count();
    }
    assert_eq!(recorded, 50);
    assert!(s.round_done());
    assert_eq!((s.counters.requests, s.counters.dispatched), (2, 50));
}

#[test]
fn each_request_goes_to_the_worker_with_the_smallest_share_of_its_capacity_in_use() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello_with_slots("a", 1));
    s.handle(Duration::ZERO, hello_with_slots("b", 3));
    // Times unknown: one evaluation per request, capacities 2 and 4 (one more than the
    // slots). Shares in use before each send: a 0/2 = b 0/4 (ties to a), then 1/2 > 0/4,
    // 1/2 > 1/4, 1/2 = 2/4 (a), 2/2 full, ...
    let to: Vec<String> = sends(&s.start_round(Duration::ZERO, 0, tasks(6)))
        .into_iter()
        .map(|(_, w, _)| w)
        .collect();
    assert_eq!(to, ["a", "b", "b", "a", "b", "b"]);
}

/// Sizes of the requests one worker is sent for `n` tasks of `took` each, each request
/// answered in one reply before the next is sent.
fn request_sizes(s: &mut Scheduler, n: usize, took: Duration) -> Vec<usize> {
    let t = Duration::ZERO;
    evaluations_take(s, took);
    let mut sizes = Vec::new();
    let mut sent = sends(&s.start_round(t, 0, tasks(n)));
    while let Some((query, worker, ids)) = sent.pop() {
        sizes.push(ids.len());
        let reply = Ok(answer_taking(&worker, &ids, score, took.as_micros() as u64));
        sent.extend(sends(&s.handle(t, Event::Reply { query, reply })));
    }
    sizes
}

#[test]
fn a_request_carries_ten_milliseconds_of_work_or_half_its_share_of_the_queue() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    // 1-ms evaluations: half the queue (15 of 30) while that is more than 10 ms, then 10 (not
    // below 1 ms, no second request is queued), then the rest.
    assert_eq!(
        request_sizes(&mut s, 30, Duration::from_millis(1)),
        [15, 10, 5]
    );
}

#[test]
fn long_evaluations_go_out_in_shrinking_requests_down_to_one() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    // Guided self-scheduling: half of what is queued each time, one at the end.
    assert_eq!(
        request_sizes(&mut s, 50, Duration::from_millis(50)),
        [25, 13, 6, 3, 2, 1]
    );
    assert_eq!(s.counters.requests, 6);
}

#[test]
fn until_evaluation_times_are_measured_a_request_carries_one_evaluation() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    // Half of 100 could outlast the initial lease of 5 s.
    let sent = sends(&s.start_round(Duration::ZERO, 0, tasks(100)));
    let sizes: Vec<usize> = sent.iter().map(|(_, _, ids)| ids.len()).collect();
    assert_eq!(sizes, [1, 1], "one per slot and one pipelined: {sent:?}");
}

#[test]
fn a_reply_carries_about_a_second_of_a_slots_work() {
    let reply_every = |ms: u64, tasks_queued: usize| {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello("a"));
        evaluations_take(&mut s, Duration::from_millis(ms));
        let out = s.start_round(Duration::ZERO, 0, tasks(tasks_queued));
        match out.first() {
            Some(Order::Send { request, .. }) => (request.evals.len(), request.reply_every),
            _ => panic!("{out:?}"),
        }
    };
    // Guided requests of half the queue; 1 s is 20 of 50 ms, 4 of 250 ms, 1 of 2 s.
    assert_eq!(reply_every(50, 100), (50, 20));
    assert_eq!(reply_every(50, 16), (8, 8));
    assert_eq!(reply_every(250, 100), (50, 4));
    assert_eq!(reply_every(2000, 100), (50, 1));
}

#[test]
fn a_request_answered_in_parts_holds_its_slot_until_its_last_part() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    evaluations_take(&mut s, Duration::from_millis(600));
    let out = s.start_round(t, 0, tasks(8));
    let Some(Order::Send { request, .. }) = out.first() else {
        panic!("{out:?}")
    };
    // 600-ms evaluations come back one per reply.
    assert_eq!((request.chunks.clone(), request.reply_every), (vec![4], 1));
    let (query, worker, ids) = sends(&out).remove(0);
    let part = |ids: &[u64]| Event::Reply {
        query,
        reply: Ok(answer(&worker, ids, score)),
    };
    let records = |out: &[Order]| {
        out.iter()
            .filter(|o| matches!(o, Order::Record { .. }))
            .count()
    };
    let out = s.handle(t, part(&ids[..1]));
    assert_eq!((records(&out), sends(&out).len()), (1, 0), "{out:?}");
    // The same part again is a copy, not an answer; part of it again is malformed.
    let out = s.handle(t, part(&ids[..1]));
    assert_eq!(records(&out), 0);
    assert_eq!(s.counters.stale_replies, 1);
    s.handle(t, part(&ids[..2]));
    assert_eq!(s.counters.malformed_replies, 1);
    let out = s.handle(t, part(&ids[1..3]));
    assert_eq!((records(&out), sends(&out).len()), (2, 0), "{out:?}");
    // The last part frees the slot: the next request goes out.
    let out = s.handle(t, part(&ids[3..]));
    assert_eq!(records(&out), 1);
    assert_eq!(sends(&out).len(), 1, "{out:?}");
    // An ended stream after the answer loses nothing.
    s.handle(t, Event::Ended { query });
    assert_eq!(s.counters.lost_replies, 0);
}

#[test]
fn the_unanswered_part_of_a_request_whose_stream_ends_goes_out_again() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    evaluations_take(&mut s, Duration::from_millis(50));
    let (query, worker, ids) = sends(&s.start_round(t, 0, tasks(8))).remove(0);
    let reply = Ok(answer(&worker, &ids[..2], score));
    s.handle(t, Event::Reply { query, reply });
    let out = s.handle(t, Event::Ended { query });
    assert_eq!(s.counters.lost_replies, 1);
    assert_eq!(s.counters.redispatched, 2);
    // The suspect worker gets one request: the two unanswered tasks are at the queue's front.
    let again = sends(&out);
    assert_eq!(again.len(), 1, "{out:?}");
    let mut front = again[0].2[..2].to_vec();
    front.sort();
    assert_eq!(front, &ids[2..]);
}

#[test]
fn a_batch_is_split_over_the_free_slots_of_one_worker() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello_with_slots("a", 4));
    evaluations_take(&mut s, Duration::from_micros(50));
    let sizes: Vec<usize> = sends(&s.start_round(t, 0, tasks(40)))
        .iter()
        .map(|(_, _, ids)| ids.len())
        .collect();
    assert_eq!(sizes, vec![10; 4]);
}

#[test]
fn a_workers_failure_is_a_failed_evaluation_sent_again_not_a_malformed_reply() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    let out = s.start_round(t, 3, tasks(1));
    let (query, worker, ids) = sends(&out).remove(0);
    let failed = |_| Err(EvalFailure::Panicked("boom".into()));
    let reply = Ok(answer(&worker, &ids, failed));
    let out = s.handle(t, Event::Reply { query, reply });
    assert_eq!(s.counters.failed_evaluations, 1);
    assert_eq!(s.counters.malformed_replies, 0);
    assert_eq!(s.counters.refused_by_worker, 0);
    assert_eq!(s.counters.redispatched, 1);
    assert_eq!(sends(&out).len(), 1, "sent again: {out:?}");
}

#[test]
fn a_worker_refusing_every_request_stops_the_run_after_five_refusals() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    let mut out = s.start_round(t, 4, tasks(1));
    let refusal = Envelope::encode(&Message::Refused("unknown job".into())).unwrap();
    for tries in 1..=MAX_ERRORS_PER_EVALUATION {
        let (query, _, _) = sends(&out).remove(0);
        let reply = Ok(refusal.clone());
        assert!(s.handle(t, Event::Reply { query, reply }).is_empty());
        out = s.handle(t, Event::Ended { query });
        assert_eq!(s.counters.refused_by_worker, u64::from(tries));
    }
    let failing = Failing {
        generation: 4,
        index: 0,
        tries: MAX_ERRORS_PER_EVALUATION,
        reason: "refused: unknown job".into(),
    };
    assert_eq!(out, vec![Order::GiveUp(failing)]);
    assert_eq!(s.counters.lost_replies, 0, "a refusal is no lost reply");
}

#[test]
fn replies_after_the_answer_are_counted_by_what_they_are() {
    let mut s = scheduler();
    let t = Duration::ZERO;
    s.handle(t, hello("a"));
    let (query, worker, ids) = sends(&s.start_round(t, 0, tasks(1))).remove(0);
    let valid = answer(&worker, &ids, score);
    s.handle(
        t,
        Event::Reply {
            query,
            reply: Ok(valid.clone()),
        },
    );
    let refusal = Envelope::encode(&Message::Refused("late".into())).unwrap();
    for reply in [
        Ok(valid.clone()),
        Ok(refusal),
        Ok(vec![0xff]),
        Err("e".into()),
    ] {
        s.handle(t, Event::Reply { query, reply });
    }
    let c = &s.counters;
    assert_eq!(
        (c.stale_replies, c.refused_by_worker, c.malformed_replies),
        (1, 1, 2)
    );
    // Once the stream ended, or on a request never sent: stale.
    s.handle(t, Event::Ended { query });
    s.handle(
        t,
        Event::Reply {
            query,
            reply: Ok(valid.clone()),
        },
    );
    let reply = Ok(valid);
    s.handle(
        t,
        Event::Reply {
            query: QueryId(99),
            reply,
        },
    );
    assert_eq!(s.counters.stale_replies, 3);
}

#[test]
fn an_expired_lease_is_a_time_out_on_the_schedulers_own_clock() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    let out = s.start_round(Duration::ZERO, 0, tasks(1));
    let (query, _, _) = sends(&out).remove(0);
    assert_eq!(s.next_wakeup(), Some(Duration::from_secs(5)));
    assert!(s.handle(Duration::from_secs(4), Event::Tick).is_empty());
    let out = s.handle(Duration::from_secs(5), Event::Tick);
    assert!(out.contains(&Order::Cancel { query }), "{out:?}");
    assert_eq!((s.counters.timeouts, s.counters.redispatched), (1, 1));
    // The worker is suspect, but it may still take the evaluation again, one at a time.
    assert_eq!(sends(&out).len(), 1);
}

fn verifying(trusted: &[&str], fraction: f64, probation: u32) -> Scheduler {
    let config = VerifyConfig {
        fraction,
        probation,
    };
    let trusted = trusted.iter().map(|&t| WorkerId::from(t));
    scheduler().with_verifier(Verifier::new(config, trusted))
}

/// Answers every request in `out` (and those the answers bring) with `score_of(worker,
/// id)`; the commands the answers gave, and the workers each evaluation went to. Fails
/// past [`MAX_ANSWERED`] requests: a scheduler that never stops sending.
fn answer_all(
    s: &mut Scheduler,
    out: Vec<Order>,
    score_of: impl Fn(&str, u64) -> f64,
) -> (Vec<Order>, BTreeMap<u64, Vec<String>>) {
    let (mut pending, mut given, mut went) = (sends(&out), Vec::new(), BTreeMap::new());
    let mut answered = 0;
    while let Some((query, worker, ids)) = pending.pop() {
        answered += 1;
        assert!(
            answered <= MAX_ANSWERED,
            "{answered} requests and still sending"
        );
        for id in &ids {
            went.entry(*id)
                .or_insert_with(Vec::new)
                .push(worker.clone());
        }
        let reply = Ok(answer(&worker, &ids, |id| {
            Ok(Score {
                fitness: score_of(&worker, id),
                ..score(id).unwrap()
            })
        }));
        let mut out = s.handle(Duration::ZERO, Event::Reply { query, reply });
        out.extend(s.handle(Duration::ZERO, Event::Ended { query }));
        pending.extend(sends(&out));
        given.extend(out);
    }
    (given, went)
}

/// Far more requests than any test's round needs (the largest has 50 tasks).
const MAX_ANSWERED: usize = 1000;

fn records(commands: &[Order]) -> BTreeMap<usize, f64> {
    commands
        .iter()
        .filter_map(|c| match c {
            Order::Record { index, score } => Some((*index, score.fitness)),
            _ => None,
        })
        .collect()
}

#[test]
fn with_a_worker_idle_the_scheduler_wakes_when_a_request_becomes_a_straggler() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    evaluations_take(&mut s, Duration::from_micros(50));
    // 50 µs expected: a straggler after the 50-ms floor; its lease is the 2-s floor.
    let out = s.start_round(Duration::ZERO, 0, tasks(1));
    assert_eq!(sends(&out).len(), 1);
    assert_eq!(s.next_wakeup(), Some(Duration::from_secs(2)), "no one idle");
    assert!(s.handle(Duration::ZERO, hello("b")).is_empty());
    assert_eq!(s.next_wakeup(), Some(STRAGGLER_FLOOR));
    let out = s.handle(STRAGGLER_FLOOR, Event::Tick);
    let copies = sends(&out);
    assert_eq!((copies.len(), copies[0].1.as_str()), (1, "b"), "{out:?}");
    assert_eq!(s.counters.straggler_duplicates, 1);
}

/// Evaluations of about 947 µs (ten per request, a worker may hold one request more than
/// its slots) of which the slowest took 60 ms: a lease of 300 ms per evaluation.
fn short_evaluations_one_slow(s: &mut Scheduler) {
    for _ in 0..63 {
        s.clock.observe(Duration::from_micros(10));
    }
    s.clock.observe(Duration::from_millis(60));
    assert_eq!(s.clock.typical(), Some(Duration::from_nanos(947_343)));
}

fn leases(commands: &[Order]) -> Vec<Duration> {
    commands
        .iter()
        .filter_map(|c| match c {
            Order::Send { lease, .. } => Some(*lease),
            _ => None,
        })
        .collect()
}

#[test]
fn a_lease_covers_the_evaluations_ahead_on_the_workers_slots() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello_with_slots("a", 2));
    short_evaluations_one_slow(&mut s);
    let out = s.start_round(Duration::ZERO, 0, tasks(20));
    // 10 evaluations each; the second waits behind 10 on two slots, 5 per slot.
    let ms = Duration::from_millis;
    assert_eq!(leases(&out), vec![ms(3000), ms(4500)], "{out:?}");
}

#[test]
fn a_request_is_a_straggler_after_three_times_its_work_and_the_work_ahead_of_it() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    short_evaluations_one_slow(&mut s);
    let out = s.start_round(Duration::ZERO, 0, tasks(20));
    assert_eq!(sends(&out).len(), 2, "ten each, the second queued on a");
    for w in ["b", "c"] {
        assert!(s.handle(Duration::ZERO, hello(w)).is_empty());
    }
    // The first expects 9.5 ms (so the 50-ms floor), the second 20 × 947 µs after 10
    // ahead of it: a straggler at 3 × 18.9 ms.
    let copies = sends(&s.handle(STRAGGLER_FLOOR, Event::Tick));
    assert_eq!(copies.len(), 1, "{copies:?}");
    let second = Duration::from_nanos(3 * 20 * 947_343);
    assert_eq!(s.next_wakeup(), Some(second));
    let copies = sends(&s.handle(second, Event::Tick));
    assert_eq!((copies.len(), copies[0].1.as_str()), (1, "c"), "{copies:?}");
}

#[test]
fn a_result_on_probation_is_recorded_once_a_trusted_worker_repeats_it() {
    let mut s = verifying(&["local"], 0.05, 10);
    s.handle(Duration::ZERO, hello("remote"));
    let out = s.start_round(Duration::ZERO, 0, tasks(4));
    assert!(sends(&out).iter().all(|(_, w, _)| w == "remote"));
    let (given, went) = answer_all(&mut s, out, |_, id| id as f64);
    assert!(records(&given).is_empty(), "nothing recorded unconfirmed");
    assert!(!s.round_done());
    // A second untrusted worker may check while no trusted one is here.
    let out = s.handle(Duration::ZERO, hello("other"));
    let (given, went2) = answer_all(&mut s, out, |_, id| id as f64);
    assert_eq!(records(&given).len(), 4);
    assert!(s.round_done());
    for (id, w) in went2 {
        assert_eq!(
            (w, &went[&id]),
            (vec!["other".to_string()], &vec!["remote".to_string()])
        );
    }
    assert_eq!((s.counters.repeated, s.counters.confirmed), (4, 4));
    assert_eq!(s.counters.mismatches, 0);
}

#[test]
fn a_liar_is_quarantined_its_lies_never_recorded_and_its_hello_refused() {
    let mut s = verifying(&["local"], 0.05, 10);
    s.handle(Duration::ZERO, hello("liar"));
    s.handle(Duration::ZERO, hello("local"));
    s.handle(Duration::ZERO, hello("colluder"));
    assert_eq!(s.worker_count(), 3);
    let out = s.start_round(Duration::ZERO, 0, tasks(6));
    let lie = |w: &str, id: u64| if w == "local" { id as f64 } else { 1e12 };
    let (given, went) = answer_all(&mut s, out, lie);
    assert!(s.round_done());
    let want: BTreeMap<usize, f64> = (0..6).map(|i| (i, i as f64)).collect();
    assert_eq!(records(&given), want, "every result is the trusted one");
    assert!(went.values().all(|w| w.len() <= 2));
    assert_eq!(s.counters.quarantined_workers, 2, "{:?}", s.counters);
    assert_eq!(s.counters.mismatches, 2, "each caught by its first lie");
    assert!(s.is_quarantined(&"liar".into()) && s.is_quarantined(&"colluder".into()));
    assert!(!s.is_quarantined(&"local".into()));
    assert_eq!(s.counters.rollbacks, 0, "nothing was taken on trust");
    assert!(!given.iter().any(|c| matches!(c, Order::RollBack { .. })));
    s.handle(Duration::ZERO, hello("liar"));
    assert_eq!(s.worker_count(), 1);
    assert_eq!(s.counters.refused_workers, 1);
}

#[test]
fn a_quarantine_throws_away_the_workers_opinions_waiting_for_a_second() {
    let mut s = verifying(&["local"], 0.05, 10);
    for w in ["liar", "other"] {
        s.handle(Duration::ZERO, hello(w));
    }
    s.start_round(Duration::ZERO, 0, tasks(3));
    let opinion = |w: &str| (WorkerId::from(w), score(0).unwrap());
    let round = s.round.as_mut().unwrap();
    round.tasks[1].opinions = vec![opinion("liar"), opinion("other")];
    round.tasks[2].opinions = vec![opinion("other")];
    assert_eq!(
        s.quarantine(&"liar".into(), &mut Vec::new()),
        None,
        "nothing on trust"
    );
    let round = s.round.as_ref().unwrap();
    let left: Vec<usize> = round.tasks.iter().map(|t| t.opinions.len()).collect();
    assert_eq!(left, vec![0, 1, 1]);
    assert_eq!(round.tasks[1].opinions[0].0.as_str(), "other");
    assert_eq!(s.counters.discarded_results, 1);
    assert_eq!((s.counters.quarantined_workers, s.worker_count()), (1, 1));
}

#[test]
fn a_verified_worker_caught_lying_by_a_sample_rolls_back_to_its_first_result_taken_on_trust() {
    let mut s = verifying(&["local"], 0.5, 2);
    s.handle(Duration::ZERO, hello("local"));
    s.handle(Duration::ZERO, hello("remote"));
    let honest = |_: &str, id: u64| id as f64;
    // Generation 0: probation, both results checked; "local" is busy only with repeats.
    let out = s.start_round(Duration::ZERO, 0, tasks(2));
    answer_all(&mut s, out, honest);
    assert!(s.round_done());
    // Generation 1: verified, about half its results taken on trust.
    let mut taken = 0;
    for generation in 1..=3 {
        let out = s.start_round(Duration::ZERO, generation, tasks(8));
        let (given, _) = answer_all(&mut s, out, honest);
        assert!(s.round_done());
        taken += records(&given).len() as u64 - s.counters.confirmed;
        if s.oldest_unconfirmed().is_some() {
            break;
        }
    }
    let oldest = s.oldest_unconfirmed().expect("a result taken on trust");
    assert!(taken > 0);
    // It now lies: the first sampled lie quarantines it and rolls back.
    let out = s.start_round(Duration::ZERO, 9, tasks(20));
    let (given, _) = answer_all(
        &mut s,
        out,
        |w, id| if w == "local" { id as f64 } else { -1.0 },
    );
    assert!(
        given.contains(&Order::RollBack { generation: oldest }),
        "{given:?}"
    );
    let after = given
        .iter()
        .skip_while(|c| !matches!(c, Order::RollBack { .. }));
    assert!(!after
        .skip(1)
        .any(|c| matches!(c, Order::Record { .. } | Order::Send { .. })));
    assert_eq!(
        (s.counters.quarantined_workers, s.counters.rollbacks),
        (1, 1)
    );
    // Its results taken on trust are thrown away with it.
    assert!(s.counters.discarded_results >= taken, "{:?}", s.counters);
    assert!(s.round_done(), "the round is dropped for the roll-back");
    assert_eq!(s.oldest_unconfirmed(), None);
}

#[test]
fn eval_ids_name_generation_and_index() {
    assert_eq!(eval_id(0, 3), 3);
    assert_eq!(eval_id(2, 1), (2 << 32) | 1);
}

/// "a" answers its one task on probation; the repeat goes to the trusted "local", which then
/// straggles, with "a" idle beside it.
fn a_repeat_straggling_beside_the_worker_it_checks() -> Scheduler {
    let mut s = verifying(&["local"], 0.05, 10);
    s.handle(Duration::ZERO, hello("a"));
    evaluations_take(&mut s, Duration::from_micros(50));
    let (query, worker, ids) = sends(&s.start_round(Duration::ZERO, 0, tasks(1))).remove(0);
    let reply = Ok(answer(&worker, &ids, score));
    s.handle(Duration::ZERO, Event::Reply { query, reply });
    s.handle(Duration::ZERO, Event::Ended { query });
    let repeat = sends(&s.handle(Duration::ZERO, hello("local")));
    assert_eq!(repeat.len(), 1, "the repeat goes to the trusted worker");
    assert_eq!(repeat[0].1, "local");
    s
}

#[test]
fn a_straggler_that_only_the_worker_it_checks_could_copy_wakes_no_one() {
    let mut s = a_repeat_straggling_beside_the_worker_it_checks();
    // "a" may not check its own result: the next wake-up is the repeat's lease (2 s), not
    // the straggler time, and a tick then sends nothing.
    assert_eq!(s.next_wakeup(), Some(Duration::from_secs(2)));
    assert!(s.handle(STRAGGLER_FLOOR, Event::Tick).is_empty());
}

#[test]
fn a_straggler_is_copied_to_an_idle_worker_that_may_check_it_whatever_its_id() {
    let mut s = a_repeat_straggling_beside_the_worker_it_checks();
    // "b" sorts after "a", the idle worker that gave the opinion under check.
    assert!(s.handle(Duration::ZERO, hello("b")).is_empty());
    assert_eq!(s.next_wakeup(), Some(STRAGGLER_FLOOR));
    let copies = sends(&s.handle(STRAGGLER_FLOOR, Event::Tick));
    assert_eq!((copies.len(), copies[0].1.as_str()), (1, "b"), "{copies:?}");
}

#[test]
fn a_worker_whose_request_ended_without_a_reply_yields_to_one_that_did_not() {
    let mut s = scheduler();
    s.handle(Duration::ZERO, hello("a"));
    s.handle(Duration::ZERO, hello("b"));
    let (query, worker, _) = sends(&s.start_round(Duration::ZERO, 0, tasks(1))).remove(0);
    assert_eq!(worker, "a", "ties go to the first id");
    // "a" may be a worker whose hello came after its liveliness ended: every request to it
    // ends at once. The evaluation goes to "b", not back to "a" for ever.
    let again = sends(&s.handle(Duration::ZERO, Event::Ended { query }));
    assert_eq!(again.len(), 1, "{again:?}");
    assert_eq!(again[0].1, "b");
    assert_eq!(s.counters.lost_replies, 1);
}
