//! Who may do what: the peer's credentials (`SO_PEERCRED`) against the operator policy.

use std::io;
use std::os::unix::net::UnixStream;

use nix::errno::Errno;
use nix::sys::socket::{getsockopt, sockopt::PeerCredentials};
use nix::unistd::{Group, Uid, User};

/// The process at the other end of a connection, as the kernel reports it
/// (`SO_PEERCRED`: its credentials when it connected; they cannot change later).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Peer {
    /// Effective user id.
    pub uid: u32,
    /// Effective group id.
    pub gid: u32,
    /// Process id.
    pub pid: i32,
}

impl Peer {
    /// The credentials of the peer of `stream`.
    pub(crate) fn of(stream: &UnixStream) -> io::Result<Self> {
        let cred = getsockopt(stream, PeerCredentials)?;
        Ok(Self {
            uid: cred.uid(),
            gid: cred.gid(),
            pid: cred.pid(),
        })
    }
}

/// Why the operator group could not be resolved.
#[derive(Debug, thiserror::Error)]
pub enum AccessError {
    /// No group has this name.
    #[error("unknown operator group {0:?}")]
    UnknownGroup(String),
    /// The group database could not be read.
    #[error("cannot look up operator group {group:?}: {}", cause.desc())]
    Lookup {
        /// The group name.
        group: String,
        /// The cause.
        cause: Errno,
    },
}

/// A group whose members are operators, resolved once (membership changes take effect
/// when the daemon resolves it again, at its next start).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OperatorGroup {
    name: String,
    gid: u32,
    members: Vec<u32>,
}

impl OperatorGroup {
    /// Looks the group `name` up: its gid and the uids of its listed members (a listed
    /// name without an account is left out).
    pub fn lookup(name: &str) -> Result<Self, AccessError> {
        let group = match Group::from_name(name) {
            Ok(Some(group)) => group,
            Ok(None) => return Err(AccessError::UnknownGroup(name.to_owned())),
            Err(cause) => {
                return Err(AccessError::Lookup {
                    group: name.to_owned(),
                    cause,
                });
            }
        };
        let members = group
            .mem
            .iter()
            .filter_map(|member| User::from_name(member).ok().flatten())
            .map(|user| user.uid.as_raw())
            .collect();
        Ok(Self {
            name: name.to_owned(),
            gid: group.gid.as_raw(),
            members,
        })
    }

    fn contains(&self, peer: &Peer) -> bool {
        peer.gid == self.gid || self.members.contains(&peer.uid)
    }
}

/// Who may send the operator commands ([`crate::Request::needs_operator`]); anyone who
/// can connect may send the others.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Access {
    uids: Vec<u32>,
    group: Option<OperatorGroup>,
    who: String,
}

impl Access {
    /// Operators are the users `uids` and the members of `group` (a peer whose
    /// effective group is the group, or who is listed in it).
    pub fn new(uids: Vec<u32>, group: Option<OperatorGroup>) -> Self {
        let mut names: Vec<String> = uids
            .iter()
            .map(|&uid| match uid {
                0 => "root".to_owned(),
                uid => format!("uid {uid}"),
            })
            .collect();
        names.dedup();
        if let Some(group) = &group {
            names.push(format!("members of group {}", group.name));
        }
        let who = match names.split_last() {
            None => "nobody".to_owned(),
            Some((last, [])) => last.clone(),
            Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        };
        Self { uids, group, who }
    }

    /// The daemon's policy: root, the daemon's own effective uid, and the members of
    /// `operator_group` if one is named (looked up now).
    pub fn for_daemon(operator_group: Option<&str>) -> Result<Self, AccessError> {
        let group = operator_group.map(OperatorGroup::lookup).transpose()?;
        let mut uids = vec![0, Uid::effective().as_raw()];
        uids.dedup();
        Ok(Self::new(uids, group))
    }

    /// True if `peer` may send operator commands.
    pub fn is_operator(&self, peer: &Peer) -> bool {
        self.uids.contains(&peer.uid) || self.group.as_ref().is_some_and(|g| g.contains(peer))
    }

    /// Who the operators are, for messages: `root, uid 998 or members of group ops`.
    pub fn operators(&self) -> &str {
        &self.who
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peer(uid: u32, gid: u32) -> Peer {
        Peer { uid, gid, pid: 1 }
    }

    #[test]
    fn operators_are_the_listed_uids_and_the_group_members() {
        let group = OperatorGroup {
            name: "ops".into(),
            gid: 900,
            members: vec![1001],
        };
        let access = Access::new(vec![0, 998], Some(group));
        assert!(access.is_operator(&peer(0, 0)));
        assert!(access.is_operator(&peer(998, 998)));
        assert!(access.is_operator(&peer(1001, 100)), "listed member");
        assert!(access.is_operator(&peer(1002, 900)), "effective group");
        assert!(!access.is_operator(&peer(1003, 100)));
        assert_eq!(access.operators(), "root, uid 998 or members of group ops");
        assert_eq!(Access::new(vec![], None).operators(), "nobody");
        assert!(!Access::new(vec![], None).is_operator(&peer(0, 0)));
    }

    #[test]
    fn the_daemon_policy_has_root_and_its_own_uid() {
        let access = Access::for_daemon(None).unwrap();
        let me = Uid::effective().as_raw();
        assert!(access.is_operator(&peer(0, 12345)));
        assert!(access.is_operator(&peer(me, 12345)));
        assert!(!access.is_operator(&peer(me.wrapping_add(54321), 12345)));
        let err = Access::for_daemon(Some("no-such-group-ehsd")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown operator group \"no-such-group-ehsd\""
        );
    }

    #[test]
    fn a_group_is_resolved_with_its_gid() {
        let gid = nix::unistd::getegid();
        let name = Group::from_gid(gid).unwrap().unwrap().name;
        let group = OperatorGroup::lookup(&name).unwrap();
        assert_eq!(group.gid, gid.as_raw());
        assert!(group.contains(&peer(54321, gid.as_raw())));
    }

    #[test]
    fn the_peer_of_a_socket_is_this_process() {
        let (a, _b) = UnixStream::pair().unwrap();
        let me = Peer::of(&a).unwrap();
        assert_eq!(me.uid, Uid::effective().as_raw());
        assert_eq!(me.gid, nix::unistd::getegid().as_raw());
        assert_eq!(me.pid, i32::try_from(std::process::id()).unwrap());
    }
}
