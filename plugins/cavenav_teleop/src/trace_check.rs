//! What makes a trace one a session could have written, checked while it is read, so that a
//! damaged or hand-made trace is an error at load instead of a replay that never ends.

use crate::{Control, InputMapper, SessionEvent, TraceRecord, TraceSession};

/// Largest session tick in a trace: 10 million, almost six days at the paper's 20 Hz. A replay
/// steps through every tick up to the last event's, so the bound bounds its length too.
pub const MAX_TRACE_TICK: u64 = 10_000_000;

/// Largest episode limit a session (and a trace's header) may give; the plan of a session
/// lists its episodes.
pub const MAX_SESSION_EPISODES: u64 = 1_000_000;

/// Checks a header's settings; the message names the field.
pub(crate) fn check_session(session: &TraceSession) -> Result<(), String> {
    if let Some(n) = session.episodes
        && !(1..=MAX_SESSION_EPISODES).contains(&n)
    {
        return Err(format!("`episodes` is {n}; it must be 1..={MAX_SESSION_EPISODES}"));
    }
    let rate = session.learning_rate;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(format!("`learning_rate` is {rate}; it must be a positive number"));
    }
    Ok(())
}

/// The rules the events of a trace follow, applied one event at a time:
///
/// - ticks never decrease and stay at most [`MAX_TRACE_TICK`];
/// - pad axes read -1 to 1 (NaN is refused too);
/// - a `training_done` event gives the round after the previous one (1 first), and as many
///   training presses (the train control) came before it at least;
/// - the session quits exactly once: the first event that quits (the `quit` event, or a key or
///   button bound to the quit control) is the end, and only events of that same tick (which
///   the session logs in the same slot) may follow it;
/// - the trace ends with that quit ([`TraceRules::finish`]): a session writes it even when its
///   episode limit ends it, so a trace without one was cut short.
#[derive(Debug, Default)]
pub(crate) struct TraceRules {
    mapper: InputMapper,
    last_tick: u64,
    train_presses: u32,
    rounds: u32,
    quit_at: Option<u64>,
}

impl TraceRules {
    /// Takes in the next event; the message says what is wrong with it.
    pub(crate) fn event(&mut self, record: &TraceRecord) -> Result<(), String> {
        let tick = record.tick;
        if tick < self.last_tick {
            return Err(format!("tick {tick} comes after tick {}: ticks never decrease", self.last_tick));
        }
        if tick > MAX_TRACE_TICK {
            return Err(format!("tick {tick} is beyond the last tick a trace may have, {MAX_TRACE_TICK}"));
        }
        self.last_tick = tick;
        if let SessionEvent::PadAxis { value, .. } = record.event
            && !(-1.0..=1.0).contains(&value)
        {
            return Err(format!("a pad axis at {value}: axes read -1 to 1"));
        }
        if let Some(quit) = self.quit_at
            && tick > quit
        {
            return Err(format!("an event at tick {tick}, after the session quit at tick {quit}"));
        }
        if let SessionEvent::TrainingDone { round } = record.event {
            if Some(round) != self.rounds.checked_add(1) {
                return Err(format!("training round {round} is done, but the last round was {}", self.rounds));
            }
            if round > self.train_presses {
                return Err(format!(
                    "training round {round} is done, but training was pressed {} times",
                    self.train_presses
                ));
            }
            self.rounds = round;
        }
        match self.mapper.apply(&record.event) {
            Some(Control::Train) => self.train_presses = self.train_presses.saturating_add(1),
            Some(Control::Quit) if self.quit_at.is_none() => self.quit_at = Some(tick),
            _ => {}
        }
        Ok(())
    }

    /// Checks that the session quit; the message says what is missing.
    pub(crate) fn finish(&self) -> Result<(), String> {
        match self.quit_at {
            Some(_) => Ok(()),
            None => Err(format!(
                "the trace ends at tick {} without the session quitting: it was cut short (a session always \
                 logs its end)",
                self.last_tick
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Key;

    fn run(events: &[(u64, SessionEvent)]) -> Result<(), String> {
        let mut rules = TraceRules::default();
        for (tick, event) in events {
            rules.event(&TraceRecord { tick: *tick, event: event.clone() })?;
        }
        rules.finish()
    }

    fn key(key: Key, pressed: bool) -> SessionEvent {
        SessionEvent::Key { key, pressed }
    }

    #[test]
    fn sessions_as_they_are_written_pass() {
        run(&[(0, key(Key::E, true)), (3, SessionEvent::TrainingDone { round: 1 }), (9, SessionEvent::Quit)]).unwrap();
        // Escape quits; its key-up in the same slot is logged too.
        run(&[(1, key(Key::W, true)), (5, key(Key::Escape, true)), (5, key(Key::Escape, false))]).unwrap();
    }

    #[test]
    fn inconsistent_traces_are_refused() {
        let cut = run(&[(0, key(Key::W, true)), (8, key(Key::W, false))]).unwrap_err();
        assert!(cut.contains("tick 8") && cut.contains("cut short"), "{cut}");
        let late = run(&[(5, SessionEvent::Quit), (6, key(Key::W, true))]).unwrap_err();
        assert!(late.contains("after the session quit at tick 5"), "{late}");
        let far = run(&[(MAX_TRACE_TICK + 1, SessionEvent::Quit)]).unwrap_err();
        assert!(far.contains("beyond"), "{far}");
        let unpressed = run(&[(3, SessionEvent::TrainingDone { round: 1 }), (4, SessionEvent::Quit)]).unwrap_err();
        assert!(unpressed.contains("pressed 0 times"), "{unpressed}");
        let skipped = run(&[
            (0, key(Key::E, true)),
            (0, key(Key::E, false)),
            (0, key(Key::E, true)),
            (3, SessionEvent::TrainingDone { round: 2 }),
        ])
        .unwrap_err();
        assert!(skipped.contains("last round was 0"), "{skipped}");
    }

    #[test]
    fn header_counts_are_bounded() {
        let mut session = TraceSession {
            preset: "paper".into(),
            suite: "test1".into(),
            seed: 0,
            episodes: Some(u64::MAX),
            model: None,
            train_seed: 0,
            learning_rate: 0.01,
            memory: false,
        };
        assert!(check_session(&session).unwrap_err().contains("`episodes`"));
        session.episodes = Some(MAX_SESSION_EPISODES);
        check_session(&session).unwrap();
        session.learning_rate = f32::INFINITY;
        assert!(check_session(&session).unwrap_err().contains("`learning_rate`"));
    }
}
