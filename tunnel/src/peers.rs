//! Which peers the tunnel bridges with.
//!
//! iceoryx2 keys the tunnel's Zenoh channels by a fingerprint of each service's description,
//! so a peer whose services are described differently never shares a channel with this one;
//! but nothing tells either side why nothing arrives, and upstream makes no promise that two
//! iceoryx2 versions with the same description speak the same frames. So each grasp-tunnel
//! says which iceoryx2 it was built with, before it offers anything: a Zenoh liveliness token
//! under [`HELLO_PREFIX`], `grasp-tunnel/hello/1/<zenoh id>/iceoryx2-<version>`, alive as long
//! as its session. [`PeerCheck`] reads the peers' tokens and the list of connected peers and
//! says whether to bridge: only while every peer has said the same iceoryx2 version as this
//! side. Otherwise the shell closes the link (nothing is bridged, nothing is misread) and
//! prints the [`Refusal`], and bridges again once that peer is gone.
//!
//! No I/O here: the shell (`main.rs`) feeds the tokens and the peer list in, with the clock.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::time::{Duration, Instant};

/// Where every grasp-tunnel's hello lives.
pub const HELLO_PREFIX: &str = "grasp-tunnel/hello";

/// The key expression matching every hello, of any scheme.
pub const HELLO_ALL: &str = "grasp-tunnel/hello/**";

/// The layout of the hello key after [`HELLO_PREFIX`]; another scheme is refused as unreadable.
pub const HELLO_SCHEME: &str = "1";

/// The test hook that makes this tunnel say (and expect) another iceoryx2 version than the one
/// it was built with: a tunnel posing as a peer of another iceoryx2 version.
pub const ICEORYX2_VERSION_OVERRIDE_ENV: &str = "GRASP_TUNNEL_ICEORYX2_VERSION_OVERRIDE";

/// What a tunnel says of itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hello {
    /// The iceoryx2 version it was built with, e.g. "0.10.0".
    pub iceoryx2: String,
}

/// A version text that cannot be part of a Zenoh key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadVersion(pub String);

impl fmt::Display for BadVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:?} is not a version: expected letters, digits, '.', '-' or '+', at least one",
            self.0
        )
    }
}

impl Hello {
    /// The hello of a tunnel built with iceoryx2 `version`.
    pub fn new(version: &str) -> Result<Self, BadVersion> {
        let ok = !version.is_empty()
            && version
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+'));
        if ok {
            Ok(Self {
                iceoryx2: version.to_owned(),
            })
        } else {
            Err(BadVersion(version.to_owned()))
        }
    }

    /// The key of this hello for the tunnel with Zenoh id `zid`.
    pub fn key(&self, zid: &str) -> String {
        format!(
            "{HELLO_PREFIX}/{HELLO_SCHEME}/{zid}/iceoryx2-{}",
            self.iceoryx2
        )
    }
}

/// What a peer's token says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Said {
    /// A hello this side reads.
    Hello(Hello),
    /// A token under the prefix in another layout (another hello scheme, say): the key.
    Unreadable(String),
}

/// The peer (its Zenoh id) and what its token under [`HELLO_PREFIX`] says; `None` for a key
/// outside the prefix or without a peer id.
pub fn parse(key: &str) -> Option<(String, Said)> {
    let rest = key.strip_prefix(HELLO_PREFIX)?.strip_prefix('/')?;
    let mut parts = rest.split('/');
    let scheme = parts.next()?;
    let zid = parts.next().filter(|z| !z.is_empty())?.to_owned();
    let tail: Vec<&str> = parts.collect();
    let unreadable = || Some((zid.clone(), Said::Unreadable(key.to_owned())));
    if scheme != HELLO_SCHEME || tail.len() != 1 {
        return unreadable();
    }
    match tail[0].strip_prefix("iceoryx2-").map(Hello::new) {
        Some(Ok(hello)) => Some((zid, Said::Hello(hello))),
        _ => unreadable(),
    }
}

/// Why nothing is bridged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The peer was built with another iceoryx2.
    OtherIceoryx2 {
        /// Its Zenoh id.
        peer: String,
        /// Its iceoryx2 version.
        theirs: String,
        /// This side's.
        ours: String,
    },
    /// The peer's token is in a layout this side does not read.
    Unreadable {
        /// Its Zenoh id.
        peer: String,
        /// The token's key.
        key: String,
    },
    /// The peer is connected but has said nothing within the grace time: not a grasp-tunnel
    /// (the upstream command line, say) or one from before the hello.
    Silent {
        /// Its Zenoh id.
        peer: String,
        /// How long it has been connected without a hello.
        waited: Duration,
    },
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const THEN: &str = "nothing is bridged while it is connected";
        match self {
            Refusal::OtherIceoryx2 { peer, theirs, ours } => write!(
                f,
                "peer {peer} runs iceoryx2 {theirs}, this tunnel iceoryx2 {ours}: refused, \
                 {THEN} (build both hosts with the same iceoryx2)"
            ),
            Refusal::Unreadable { peer, key } => write!(
                f,
                "peer {peer} announced itself as {key:?}, which this tunnel cannot read (another \
                 grasp-tunnel release?): refused, {THEN}"
            ),
            Refusal::Silent { peer, waited } => write!(
                f,
                "peer {peer} has not said which iceoryx2 it runs after {} ms (not a grasp-tunnel?): \
                 refused, {THEN}",
                waited.as_millis()
            ),
        }
    }
}

/// What to do now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Every peer runs this side's iceoryx2 (or there is none): bridge.
    Bridge,
    /// A peer is connected that has not said hello yet (within the grace time): discover and
    /// move nothing until it has.
    Wait {
        /// The first such peer (by id).
        peer: String,
    },
    /// Close the link.
    Refuse(Refusal),
}

/// The peers seen and what they said.
#[derive(Debug)]
pub struct PeerCheck {
    ours: Hello,
    own: String,
    grace: Duration,
    said: BTreeMap<String, Said>,
    /// Peers that have said something at some time: once its token is gone, such a peer is
    /// leaving (Zenoh may list a dead session as connected a little longer), not
    /// silent. A restarted tunnel is a new Zenoh id.
    heard: BTreeSet<String>,
    /// Connected peers that have never said anything, and since when they are seen so.
    silent: BTreeMap<String, Instant>,
}

impl PeerCheck {
    /// A check for the tunnel with Zenoh id `own` saying `ours`; a connected peer may stay
    /// silent for `grace` before it is refused.
    pub fn new(ours: Hello, own: &str, grace: Duration) -> Self {
        Self {
            ours,
            own: own.to_owned(),
            grace,
            said: BTreeMap::new(),
            heard: BTreeSet::new(),
            silent: BTreeMap::new(),
        }
    }

    /// A token under the prefix appeared (`alive`) or went away; this side's own and keys
    /// outside the prefix are ignored.
    pub fn on_token(&mut self, key: &str, alive: bool) {
        let Some((zid, said)) = parse(key) else {
            return;
        };
        if zid == self.own {
            return;
        }
        if alive {
            self.heard.insert(zid.clone());
            self.silent.remove(&zid);
            self.said.insert(zid, said);
        } else if self.said.get(&zid) == Some(&said) {
            self.said.remove(&zid);
        }
    }

    /// The peers connected now (Zenoh ids), seen at `now`.
    pub fn connected<I: IntoIterator<Item = String>>(&mut self, peers: I, now: Instant) {
        let mut next = BTreeMap::new();
        for zid in peers {
            if zid == self.own || self.said.contains_key(&zid) || self.heard.contains(&zid) {
                continue;
            }
            let since = self.silent.get(&zid).copied().unwrap_or(now);
            next.insert(zid, since);
        }
        self.silent = next;
    }

    /// What to do at `now`: refuse on the first peer (by id) that said something else than
    /// this side, or that has been connected without ever saying anything for longer than the
    /// grace time; wait while such a peer is within it; bridge otherwise.
    pub fn verdict(&self, now: Instant) -> Verdict {
        for (peer, said) in &self.said {
            match said {
                Said::Hello(h) if *h == self.ours => {}
                Said::Hello(h) => {
                    return Verdict::Refuse(Refusal::OtherIceoryx2 {
                        peer: peer.clone(),
                        theirs: h.iceoryx2.clone(),
                        ours: self.ours.iceoryx2.clone(),
                    })
                }
                Said::Unreadable(key) => {
                    return Verdict::Refuse(Refusal::Unreadable {
                        peer: peer.clone(),
                        key: key.clone(),
                    })
                }
            }
        }
        let mut wait = None;
        for (peer, since) in &self.silent {
            let waited = now.saturating_duration_since(*since);
            if waited > self.grace {
                return Verdict::Refuse(Refusal::Silent {
                    peer: peer.clone(),
                    waited,
                });
            }
            wait.get_or_insert_with(|| peer.clone());
        }
        match wait {
            Some(peer) => Verdict::Wait { peer },
            None => Verdict::Bridge,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    const OWN: &str = "aa01";
    const PEER: &str = "bb02";
    const GRACE: Duration = Duration::from_millis(1000);

    fn hello(v: &str) -> Hello {
        Hello::new(v).unwrap()
    }

    fn check() -> PeerCheck {
        PeerCheck::new(hello("0.10.0"), OWN, GRACE)
    }

    fn waiting_for(peer: &str) -> Verdict {
        Verdict::Wait {
            peer: peer.to_owned(),
        }
    }

    #[test]
    fn a_hello_key_round_trips() {
        let h = hello("0.10.0");
        let key = h.key(PEER);
        assert_eq!(key, "grasp-tunnel/hello/1/bb02/iceoryx2-0.10.0");
        assert_eq!(parse(&key), Some((PEER.to_owned(), Said::Hello(h))));
    }

    #[test]
    fn versions_that_cannot_be_part_of_a_key_are_refused() {
        for bad in ["", "0.10/0", "0.*", "a b", "0.10.0?", "#1", "$x"] {
            assert_eq!(Hello::new(bad), Err(BadVersion(bad.to_owned())), "{bad:?}");
        }
        for good in ["0.10.0", "0.11.0-rc.1", "1.0.0+build.7"] {
            assert!(Hello::new(good).is_ok(), "{good:?}");
        }
    }

    #[test]
    fn keys_outside_the_prefix_or_without_a_peer_are_not_hellos() {
        for key in [
            "iox2/v1/offer/a/b/c",
            "grasp-tunnel/hellothere/1/bb02/iceoryx2-0.10.0",
            "grasp-tunnel/hello",
            "grasp-tunnel/hello/1",
            "grasp-tunnel/hello/1//iceoryx2-0.10.0",
        ] {
            assert_eq!(parse(key), None, "{key}");
        }
    }

    #[test]
    fn other_schemes_and_layouts_are_unreadable() {
        for key in [
            "grasp-tunnel/hello/2/bb02/iceoryx2-0.10.0",
            "grasp-tunnel/hello/1/bb02",
            "grasp-tunnel/hello/1/bb02/iceoryx2-0.10.0/extra",
            "grasp-tunnel/hello/1/bb02/zenoh-1.9.0",
            "grasp-tunnel/hello/1/bb02/iceoryx2-",
        ] {
            assert_eq!(
                parse(key),
                Some((PEER.to_owned(), Said::Unreadable(key.to_owned()))),
                "{key}"
            );
        }
    }

    #[test]
    fn no_peer_bridges_and_a_peer_with_the_same_version_bridges() {
        let now = Instant::now();
        let mut c = check();
        assert_eq!(c.verdict(now), Verdict::Bridge);
        c.on_token(&hello("0.10.0").key(PEER), true);
        c.connected([PEER.to_owned()], now);
        assert_eq!(c.verdict(now), Verdict::Bridge);
    }

    #[test]
    fn a_peer_with_another_iceoryx2_is_refused_until_it_is_gone() {
        let now = Instant::now();
        let mut c = check();
        let key = hello("0.9.0").key(PEER);
        c.on_token(&key, true);
        let expected = Refusal::OtherIceoryx2 {
            peer: PEER.to_owned(),
            theirs: "0.9.0".to_owned(),
            ours: "0.10.0".to_owned(),
        };
        assert_eq!(c.verdict(now), Verdict::Refuse(expected.clone()));
        assert_eq!(
            expected.to_string(),
            "peer bb02 runs iceoryx2 0.9.0, this tunnel iceoryx2 0.10.0: refused, nothing is \
             bridged while it is connected (build both hosts with the same iceoryx2)"
        );
        c.on_token(&key, false);
        assert_eq!(c.verdict(now), Verdict::Bridge);
    }

    #[test]
    fn the_first_refused_peer_wins_over_good_ones() {
        let now = Instant::now();
        let mut c = check();
        c.on_token(&hello("0.10.0").key("cc03"), true);
        c.on_token(&hello("0.11.0").key(PEER), true);
        c.on_token(&hello("0.10.0").key("aa00"), true);
        let Verdict::Refuse(Refusal::OtherIceoryx2 { peer, .. }) = c.verdict(now) else {
            panic!("not refused: {:?}", c.verdict(now));
        };
        assert_eq!(peer, PEER);
    }

    #[test]
    fn an_unreadable_hello_is_refused() {
        let mut c = check();
        let key = "grasp-tunnel/hello/2/bb02/iceoryx2-0.10.0";
        c.on_token(key, true);
        assert_eq!(
            c.verdict(Instant::now()),
            Verdict::Refuse(Refusal::Unreadable {
                peer: PEER.to_owned(),
                key: key.to_owned()
            })
        );
    }

    #[test]
    fn this_sides_own_token_is_ignored_even_posing_as_another_version() {
        let mut c = check();
        c.on_token(&hello("0.9.0").key(OWN), true);
        c.connected([OWN.to_owned()], Instant::now());
        assert_eq!(c.verdict(Instant::now()), Verdict::Bridge);
    }

    #[test]
    fn a_silent_peer_is_waited_for_then_refused_then_bridged_once_it_says_hello() {
        let t0 = Instant::now();
        let mut c = check();
        let wait = waiting_for(PEER);
        c.connected([PEER.to_owned()], t0);
        assert_eq!(c.verdict(t0), wait);
        // Seen again later: the first sighting counts.
        c.connected([PEER.to_owned()], t0 + GRACE / 2);
        assert_eq!(c.verdict(t0 + GRACE), wait);
        let late = t0 + GRACE + Duration::from_millis(1);
        assert_eq!(
            c.verdict(late),
            Verdict::Refuse(Refusal::Silent {
                peer: PEER.to_owned(),
                waited: GRACE + Duration::from_millis(1)
            })
        );
        c.on_token(&hello("0.10.0").key(PEER), true);
        assert_eq!(c.verdict(late), Verdict::Bridge);
    }

    #[test]
    fn a_silent_peer_that_disconnects_and_returns_waits_afresh() {
        let t0 = Instant::now();
        let mut c = check();
        c.connected([PEER.to_owned()], t0);
        c.connected([], t0 + GRACE);
        assert_eq!(c.verdict(t0 + GRACE), Verdict::Bridge);
        c.connected([PEER.to_owned()], t0 + 2 * GRACE);
        assert_eq!(c.verdict(t0 + 2 * GRACE), waiting_for(PEER));
    }

    #[test]
    fn a_peer_that_said_hello_and_left_is_not_waited_for_while_zenoh_still_lists_it() {
        let t0 = Instant::now();
        let mut c = check();
        let key = hello("0.10.0").key(PEER);
        c.on_token(&key, true);
        c.connected([PEER.to_owned()], t0);
        // Killed: its token is withdrawn before Zenoh drops it from the connected peers.
        c.on_token(&key, false);
        c.connected([PEER.to_owned()], t0 + GRACE);
        assert_eq!(c.verdict(t0 + 3 * GRACE), Verdict::Bridge);
        // The same for a refused peer that left.
        let other = hello("0.9.0").key("cc03");
        c.on_token(&other, true);
        assert!(matches!(c.verdict(t0), Verdict::Refuse(_)));
        c.on_token(&other, false);
        c.connected(["cc03".to_owned()], t0 + GRACE);
        assert_eq!(c.verdict(t0 + 3 * GRACE), Verdict::Bridge);
    }

    #[test]
    fn silence_counts_from_when_the_peer_is_first_seen_silent() {
        let t0 = Instant::now();
        let mut c = check();
        c.connected([], t0);
        let later = t0 + 5 * GRACE;
        c.connected([PEER.to_owned()], later);
        assert_eq!(c.verdict(later + GRACE / 2), waiting_for(PEER));
    }

    #[test]
    fn a_withdrawn_token_that_was_replaced_does_not_remove_the_new_one() {
        let now = Instant::now();
        let mut c = check();
        // The peer restarted posing as another version: the old token's withdrawal may arrive
        // after the new token.
        c.on_token(&hello("0.10.0").key(PEER), true);
        c.on_token(&hello("0.9.0").key(PEER), true);
        c.on_token(&hello("0.10.0").key(PEER), false);
        assert!(matches!(c.verdict(now), Verdict::Refuse(_)));
    }
}
