//! What the bridge asks of the autopilot besides modes: the message streams its profile
//! needs, one SET_MESSAGE_INTERVAL at a time (a COMMAND_ACK does not say which request it
//! answers), and HOME_POSITION when a peer has to be placed before home is known.
//!
//! Pure: the bridge says what it heard, and this says what to ask next.

/// A stream request: message id and rate (Hz).
pub(super) type Stream = (u32, f32);

/// HOME_POSITION is asked for at most this often (s).
const HOME_EVERY_S: f64 = 1.0;

/// The requests of one autopilot.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Requests {
    /// The profile's list was made (after the autopilot became known).
    streams_listed: bool,
    /// Streams whose interval the autopilot has not acknowledged yet, requested one at a time
    /// and again with every heartbeat until acknowledged: a lost request must not leave a
    /// stream at its default.
    streams_todo: Vec<Stream>,
    /// When HOME_POSITION was last asked for.
    home_asked_s: f64,
}

impl Default for Requests {
    fn default() -> Self {
        Self { streams_listed: false, streams_todo: Vec::new(), home_asked_s: f64::NEG_INFINITY }
    }
}

impl Requests {
    /// The streams are listed again at the next heartbeat (new conventions).
    pub(super) fn list_again(&mut self) {
        self.streams_listed = false;
    }

    /// Everything asked is void (a rebooted autopilot).
    pub(super) fn forget(&mut self) {
        self.streams_listed = false;
        self.streams_todo.clear();
    }

    /// With a heartbeat of a known autopilot: the request to send (the first still waiting);
    /// the list is made once, by `list`.
    pub(super) fn on_heartbeat(&mut self, list: impl FnOnce() -> Vec<Stream>) -> Option<Stream> {
        if !self.streams_listed {
            self.streams_listed = true;
            self.streams_todo = list();
        }
        self.streams_todo.first().copied()
    }

    /// A stream request is waiting for its answer.
    pub(super) fn waiting(&self) -> bool {
        !self.streams_todo.is_empty()
    }

    /// A SET_MESSAGE_INTERVAL answer: the request it answers, and the next one to send.
    pub(super) fn on_answer(&mut self) -> Option<(Stream, Option<Stream>)> {
        if self.streams_todo.is_empty() {
            return None;
        }
        let answered = self.streams_todo.remove(0);
        Some((answered, self.streams_todo.first().copied()))
    }

    /// Whether to ask for HOME_POSITION now.
    pub(super) fn ask_home(&mut self, now_s: f64) -> bool {
        let ask = now_s - self.home_asked_s > HOME_EVERY_S;
        if ask {
            self.home_asked_s = now_s;
        }
        ask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIST: [Stream; 3] = [(331, 50.0), (11037, 50.0), (245, 2.0)];

    #[test]
    fn streams_are_asked_one_at_a_time_until_each_is_answered() {
        let mut r = Requests::default();
        let mut made = 0;
        let mut list = || {
            made += 1;
            LIST.to_vec()
        };
        // Heartbeat → first request; a lost request is sent again with the next heartbeat.
        assert_eq!(r.on_heartbeat(&mut list), Some(LIST[0]));
        assert_eq!(r.on_heartbeat(&mut list), Some(LIST[0]));
        assert!(r.waiting());
        // Each answer names the request it answers and the next to send.
        assert_eq!(r.on_answer(), Some((LIST[0], Some(LIST[1]))));
        assert_eq!(r.on_answer(), Some((LIST[1], Some(LIST[2]))));
        assert_eq!(r.on_heartbeat(&mut list), Some(LIST[2]));
        assert_eq!(r.on_answer(), Some((LIST[2], None)));
        // Done: a stray answer is nobody's, a heartbeat asks nothing.
        assert!(!r.waiting());
        assert_eq!(r.on_answer(), None);
        assert_eq!(r.on_heartbeat(&mut list), None);
        assert_eq!(made, 1, "the list is made once");
    }

    #[test]
    fn new_conventions_list_again_and_a_reboot_forgets() {
        let mut r = Requests::default();
        assert_eq!(r.on_heartbeat(|| LIST.to_vec()), Some(LIST[0]));
        r.list_again();
        assert_eq!(r.on_heartbeat(|| vec![(32, 50.0)]), Some((32, 50.0)));
        r.forget();
        assert!(!r.waiting());
        assert_eq!(r.on_heartbeat(|| LIST[1..].to_vec()), Some(LIST[1]));
    }

    #[test]
    fn home_is_asked_at_most_once_a_second() {
        let mut r = Requests::default();
        let asked: Vec<bool> = [0.0, 0.5, 1.0, 1.01, 1.5, 2.2].iter().map(|&t| r.ask_home(t)).collect();
        assert_eq!(asked, [true, false, false, true, false, true]);
    }
}
