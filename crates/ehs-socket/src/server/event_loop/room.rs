//! Closing connections: to make room for a new one when [`MAX_CONNECTIONS`] are open,
//! at the idle timeout, at the end of a refused connection's e-stop grace, and when it
//! takes no output. Before the server closes a connection for any of these, it reads
//! what the client has sent already: an `estop` in it runs, and a complete request
//! keeps the connection (it is answered instead).

use crate::server::clock::Moment;

use tracing::debug;

use super::{EventLoop, Handler, sample};
use crate::Response;
use crate::server::connection::{Phase, STREAM_BACKLOG};
use crate::server::limits::{Admit, MAX_CONNECTIONS, QUIET_GRACE};

impl<H: Handler + Sync> EventLoop<'_, '_, '_, H> {
    /// Makes room for a new connection of `uid` by closing, of the uid holding the
    /// most connections (`uid` itself if it holds as many), the one quiet longest and
    /// for at least [`QUIET_GRACE`] (nothing queued, running or unsent, not
    /// streaming), with a last line saying why; failing that, `uid`'s own. With none
    /// such, nothing is closed.
    pub(super) fn make_room_for(&mut self, uid: u32, now: Moment) {
        let heaviest = self.admission.heaviest(uid);
        for victim in [heaviest, uid] {
            if self.close_quiet_longest(victim, now) {
                return;
            }
        }
    }

    /// Closes `victim`'s connection quiet longest, if one has been for [`QUIET_GRACE`]
    /// once what it sent is read; true if one was (or had gone).
    fn close_quiet_longest(&mut self, victim: u32, now: Moment) -> bool {
        let mut quiet: Vec<(Moment, u64)> = self
            .conns
            .iter()
            .filter(|(_, c)| {
                c.peer.uid == victim && c.admitted == Admit::Served && c.evictable(now, QUIET_GRACE)
            })
            .map(|(&id, c)| (c.idle_since.max(c.heard_at), id))
            .collect();
        quiet.sort_unstable();
        for (_, id) in quiet {
            self.drain(id, now);
            let Some(conn) = self.conns.get(&id) else {
                continue;
            };
            if conn.finished() {
                // Drained to its end: the client had gone.
                self.remove(id);
                return true;
            }
            if !conn.evictable(now, QUIET_GRACE) {
                continue;
            }
            let held = self.admission.open(victim);
            if let Some(mut conn) = self.remove(id) {
                let reason = format!(
                    "closed: all {MAX_CONNECTIONS} control connections are open, {held} of \
                     them uid {victim}'s; this one, quiet longest, made room for a newer one"
                );
                conn.send_line(&Response::error(reason), now);
                let _ = conn.flush(now);
            }
            return true;
        }
        false
    }

    /// Reads what connection `id`'s client has sent and runs its complete lines (an
    /// e-stop at once), so that closing it loses nothing already sent.
    pub(super) fn drain(&mut self, id: u64, now: Moment) {
        let Some(conn) = self.conns.get_mut(&id) else {
            return;
        };
        if conn.gone {
            return;
        }
        if !conn.eof
            && let Err(e) = conn.read(now)
        {
            debug!("control socket: read failed: {}", crate::io::describe(&e));
            conn.gone = true;
            return;
        }
        self.take_lines(id, now);
    }

    /// Closes the connection over a limit kept longest (with its reason, after running
    /// an e-stop it sent), to make room for a newer one's e-stop.
    pub(super) fn evict_oldest_refused(&mut self, now: Moment) {
        let oldest = self
            .conns
            .iter()
            .find(|(_, c)| matches!(c.phase, Phase::Refused(_)) && !c.gone)
            .map(|(&id, _)| id);
        let Some(id) = oldest else {
            return;
        };
        self.drain(id, now);
        if let Some(conn) = self.conns.get_mut(&id) {
            if let Phase::Refused(reason) = &conn.phase {
                let reason = Response::error(reason.clone());
                conn.send_line(&reason, now);
            }
            let _ = conn.flush(now);
            conn.gone = true;
        }
    }

    /// Timeouts, telemetry samples and output, for every connection.
    pub(super) fn run_timers(&mut self, now: Moment) {
        let timeout = self.setup.limits.idle_timeout;
        let due: Vec<u64> = self
            .conns
            .iter()
            .filter(|(_, c)| !c.gone && c.closing_reason(now, timeout).is_some())
            .map(|(&id, _)| id)
            .collect();
        for id in due {
            // What arrived since the poll is read first: a request in it is run.
            self.drain(id, now);
            if let Some(conn) = self.conns.get_mut(&id)
                && !conn.gone
                && let Some(error) = conn.closing_reason(now, timeout)
            {
                conn.send_line(&Response::error(error), now);
                conn.phase = Phase::Closing;
            }
        }
        for conn in self.conns.values_mut() {
            if conn.gone {
                continue;
            }
            if conn.stall_deadline(timeout).is_some_and(|d| now >= d) {
                debug!("control socket: a client took no output for {timeout:?}; closed");
                conn.gone = true;
                continue;
            }
            let backlog = conn.backlog();
            if let Phase::Streaming(stream) = &mut conn.phase
                && now >= stream.next
            {
                stream.next = (stream.next + stream.period).max(now);
                if backlog < STREAM_BACKLOG
                    && let Ok(Some(line)) = sample(self.handler, stream.joint.as_deref())
                {
                    conn.send_line(&line, now);
                }
            }
            if conn.wants_output()
                && let Err(e) = conn.flush(now)
            {
                debug!("control socket: client gone: {}", crate::io::describe(&e));
                conn.gone = true;
            }
        }
    }
}
