use std::io;

use embedded_can::Id;
use nix::errno::Errno;
use nix::net::if_::InterfaceFlags;
use nix::sys::socket::{AddressFamily, SockFlag, SockProtocol, SockType};
use socketcan::frame::can_frame_default;
use socketcan::{CanAddr, CanFilter, CanFrame, CanSocket, EmbeddedFrame, Socket, SocketOptions};

use crate::{BusError, BusState, CanBus, Frame, IfName};

/// The kernel's limit on receive filters per raw CAN socket (`CAN_RAW_FILTER_MAX`).
const MAX_RECEIVE_IDS: usize = 512;

/// Error frames [`SocketCanBus::try_recv`] consumes at most per call, which
/// bounds its run time while a faulty controller floods error frames.
const MAX_ERROR_FRAMES_PER_CALL: usize = 16;

// Error classes in the CAN ID of an error frame, and controller status bits in
// its data byte 1 (linux/can/error.h).
const ERR_CRTL: u32 = libc::CAN_ERR_CRTL;
const ERR_BUSOFF: u32 = libc::CAN_ERR_BUSOFF;
const ERR_RESTARTED: u32 = libc::CAN_ERR_RESTARTED;
const CRTL_WARNING: u8 = (libc::CAN_ERR_CRTL_RX_WARNING | libc::CAN_ERR_CRTL_TX_WARNING) as u8;
const CRTL_PASSIVE: u8 = (libc::CAN_ERR_CRTL_RX_PASSIVE | libc::CAN_ERR_CRTL_TX_PASSIVE) as u8;
const CRTL_ACTIVE: u8 = libc::CAN_ERR_CRTL_ACTIVE as u8;

/// Why [`SocketCanBus::open`] failed. Each message names the interface and the cause.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The name cannot be a Linux interface name.
    #[error("invalid CAN interface name {iface:?} (1-15 bytes, no '/', ':' or whitespace)")]
    InvalidName {
        /// The name given.
        iface: String,
    },
    /// More receive IDs than the kernel accepts as filters.
    #[error(
        "cannot open CAN interface {iface}: {count} receive IDs, the kernel allows at most {MAX_RECEIVE_IDS}"
    )]
    TooManyIds {
        /// The interface.
        iface: IfName,
        /// How many IDs were given.
        count: usize,
    },
    /// The running kernel lacks AF_CAN or CAN_RAW.
    #[error(
        "cannot open CAN interface {iface}: this kernel has no CAN support ({cause}); \
         load the CAN modules (modprobe can-raw) or, on a kernel built without CAN, \
         run the vcan tests in a VM with `cargo xtask vcan-test`"
    )]
    NoCanSupport {
        /// The interface.
        iface: IfName,
        /// What the kernel reported.
        cause: &'static str,
    },
    /// No interface of that name exists.
    #[error("no such CAN interface '{iface}'")]
    NoSuchInterface {
        /// The interface.
        iface: IfName,
    },
    /// The interface exists but is not a CAN interface.
    #[error("interface '{iface}' is not a CAN interface")]
    NotCan {
        /// The interface.
        iface: IfName,
    },
    /// The interface is administratively down.
    #[error("interface {iface} is down")]
    Down {
        /// The interface.
        iface: IfName,
    },
    /// Any other operating-system error, with the step that failed.
    #[error("cannot open CAN interface {iface}: {step} failed: {errno}")]
    Os {
        /// The interface.
        iface: IfName,
        /// The step that failed.
        step: &'static str,
        /// The error number.
        errno: Errno,
    },
}

/// A classic-CAN raw SocketCAN socket implementing [`CanBus`].
///
/// The socket is non-blocking, receives only the IDs given to [`open`](Self::open)
/// (kernel filters; remote frames with those IDs pass, so the protocol layer can
/// reject them), and receives all error frames, which update [`state`](CanBus::state)
/// and are never returned as frames.
///
/// Error-frame to [`BusState`] mapping (classes and bits of linux/can/error.h):
///
/// | error frame | state |
/// |---|---|
/// | `CAN_ERR_BUSOFF` | `BusOff` |
/// | `CAN_ERR_CRTL` with `RX_PASSIVE` or `TX_PASSIVE` | `ErrorPassive` |
/// | `CAN_ERR_CRTL` with `ACTIVE`, `RX_WARNING` or `TX_WARNING` | `ErrorActive` |
/// | `CAN_ERR_RESTARTED` (controller restarted after bus-off) | `ErrorActive` |
/// | anything else (protocol, ACK, arbitration, overflow, ...) | unchanged |
///
/// An `ENETDOWN` from send or receive reports [`BusState::Down`] until a frame
/// is sent or received again. To bound its run time, one `try_recv` consumes
/// at most 16 error frames and then returns `Ok(None)`.
#[derive(Debug)]
pub struct SocketCanBus {
    socket: CanSocket,
    iface: IfName,
    controller: BusState,
    link_down: bool,
}

impl SocketCanBus {
    /// Opens `iface` for classic CAN frames, receiving only frames whose ID is in
    /// `ids` (an empty slice makes a send-only bus).
    pub fn open(iface: &str, ids: &[Id]) -> Result<Self, OpenError> {
        let name = IfName::new(iface).ok_or_else(|| OpenError::InvalidName {
            iface: iface.to_owned(),
        })?;
        if ids.len() > MAX_RECEIVE_IDS {
            return Err(OpenError::TooManyIds {
                iface: name,
                count: ids.len(),
            });
        }
        let os = |step, errno| OpenError::Os {
            iface: name,
            step,
            errno,
        };

        let fd = nix::sys::socket::socket(
            AddressFamily::Can,
            SockType::Raw,
            SockFlag::SOCK_CLOEXEC | SockFlag::SOCK_NONBLOCK,
            SockProtocol::CanRaw,
        )
        .map_err(|errno| match errno {
            Errno::EAFNOSUPPORT => OpenError::NoCanSupport {
                iface: name,
                cause: "address family not supported",
            },
            Errno::EPROTONOSUPPORT => OpenError::NoCanSupport {
                iface: name,
                cause: "raw CAN protocol not supported",
            },
            errno => os("creating the socket", errno),
        })?;
        let socket = CanSocket::from(fd);

        let ifindex = nix::net::if_::if_nametoindex(iface).map_err(|errno| match errno {
            Errno::ENODEV => OpenError::NoSuchInterface { iface: name },
            errno => os("looking up the interface", errno),
        })?;
        check_link(name)?;

        let filters: Vec<CanFilter> = ids.iter().map(|&id| exact_filter(id)).collect();
        let filtered = if filters.is_empty() {
            socket.set_filter_drop_all()
        } else {
            socket.set_filters(&filters)
        };
        filtered.map_err(|e| os("setting receive filters", errno_of(&e)))?;
        socket
            .set_error_filter_accept_all()
            .map_err(|e| os("enabling error frames", errno_of(&e)))?;
        socket
            .as_raw_socket()
            .bind(&CanAddr::new(ifindex).into_sock_addr())
            .map_err(|e| match errno_of(&e) {
                Errno::ENODEV => OpenError::NotCan { iface: name },
                errno => os("binding to the interface", errno),
            })?;

        Ok(Self {
            socket,
            iface: name,
            controller: BusState::ErrorActive,
            link_down: false,
        })
    }

    /// The interface this bus is bound to.
    pub fn iface(&self) -> IfName {
        self.iface
    }

    fn bus_error(&mut self, error: &io::Error) -> BusError {
        let iface = self.iface;
        match errno_of(error) {
            Errno::ENETDOWN => {
                self.link_down = true;
                BusError::Down { iface }
            }
            Errno::EAGAIN | Errno::ENOBUFS => BusError::TxQueueFull { iface },
            errno => BusError::Os { iface, errno },
        }
    }
}

impl CanBus for SocketCanBus {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        for _ in 0..MAX_ERROR_FRAMES_PER_CALL {
            let frame = match self.socket.read_frame() {
                Ok(frame) => frame,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(self.bus_error(&e)),
            };
            self.link_down = false;
            match frame {
                CanFrame::Data(frame) => {
                    return Ok(Some(Frame::data_frame(frame.id(), frame.data())));
                }
                CanFrame::Remote(frame) => {
                    return Ok(Some(Frame::remote_frame(frame.id(), frame.dlc())));
                }
                CanFrame::Error(frame) => {
                    self.controller =
                        state_after_error_frame(self.controller, frame.error_bits(), frame.data());
                }
            }
        }
        Ok(None)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        match self.socket.write_frame(&to_socketcan(frame)) {
            Ok(()) => {
                self.link_down = false;
                Ok(())
            }
            Err(e) => Err(self.bus_error(&e)),
        }
    }

    fn state(&self) -> BusState {
        if self.link_down {
            BusState::Down
        } else {
            self.controller
        }
    }
}

/// The controller state after an error frame with error-class bits `class`
/// (its CAN ID without flags) and payload `data`, starting from `current`.
/// See [`SocketCanBus`] for the mapping.
pub(crate) fn state_after_error_frame(current: BusState, class: u32, data: &[u8]) -> BusState {
    let controller = if class & ERR_CRTL != 0 {
        data.get(1).copied().unwrap_or(0)
    } else {
        0
    };
    if class & ERR_BUSOFF != 0 {
        BusState::BusOff
    } else if controller & CRTL_PASSIVE != 0 {
        BusState::ErrorPassive
    } else if class & ERR_RESTARTED != 0 || controller & (CRTL_ACTIVE | CRTL_WARNING) != 0 {
        BusState::ErrorActive
    } else {
        current
    }
}

/// A kernel filter passing exactly `id` (standard and extended kept apart),
/// data and remote frames alike.
fn exact_filter(id: Id) -> CanFilter {
    match id {
        Id::Standard(id) => CanFilter::new(
            u32::from(id.as_raw()),
            libc::CAN_EFF_FLAG | libc::CAN_SFF_MASK,
        ),
        Id::Extended(id) => CanFilter::new(
            id.as_raw() | libc::CAN_EFF_FLAG,
            libc::CAN_EFF_FLAG | libc::CAN_EFF_MASK,
        ),
    }
}

fn to_socketcan(frame: &Frame) -> CanFrame {
    let mut raw = can_frame_default();
    raw.can_id = match frame.id() {
        Id::Standard(id) => u32::from(id.as_raw()),
        Id::Extended(id) => id.as_raw() | libc::CAN_EFF_FLAG,
    };
    if frame.is_remote_frame() {
        raw.can_id |= libc::CAN_RTR_FLAG;
    }
    raw.can_dlc = frame.dlc() as u8;
    raw.data[..frame.data().len()].copy_from_slice(frame.data());
    CanFrame::from(raw)
}

/// The errno of an I/O error; `EIO` for the rare error that carries none
/// (a short read, which a raw CAN socket does not produce).
fn errno_of(error: &io::Error) -> Errno {
    error.raw_os_error().map_or(Errno::EIO, Errno::from_raw)
}

/// Fails if `iface` is not a CAN interface or is down. Interfaces without a
/// hardware address (vcan has none) have no link-layer entry telling their
/// type: `bind` judges those.
fn check_link(iface: IfName) -> Result<(), OpenError> {
    let addresses = nix::ifaddrs::getifaddrs().map_err(|errno| OpenError::Os {
        iface,
        step: "reading the interface flags",
        errno,
    })?;
    let mut flags = None;
    let mut hardware_type = None;
    for address in addresses.filter(|address| address.interface_name == iface.as_str()) {
        flags.get_or_insert(address.flags);
        if let Some(link) = address.address.as_ref().and_then(|a| a.as_link_addr()) {
            hardware_type = Some(link.hatype());
        }
    }
    if hardware_type.is_some_and(|hatype| hatype != libc::ARPHRD_CAN) {
        return Err(OpenError::NotCan { iface });
    }
    if flags.is_some_and(|flags| !flags.contains(InterfaceFlags::IFF_UP)) {
        return Err(OpenError::Down { iface });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{ExtendedId, StandardId};

    const PASSIVE_RX: [u8; 8] = [0, libc::CAN_ERR_CRTL_RX_PASSIVE as u8, 0, 0, 0, 0, 0, 130];
    const PASSIVE_TX: [u8; 8] = [0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 128, 0];
    const WARNING: [u8; 8] = [0, libc::CAN_ERR_CRTL_TX_WARNING as u8, 0, 0, 0, 0, 96, 0];
    const ACTIVE: [u8; 8] = [0, libc::CAN_ERR_CRTL_ACTIVE as u8, 0, 0, 0, 0, 0, 0];
    const OVERFLOW: [u8; 8] = [0, libc::CAN_ERR_CRTL_RX_OVERFLOW as u8, 0, 0, 0, 0, 0, 0];

    #[test]
    fn error_frames_map_to_bus_states() {
        use BusState::*;
        let cases = [
            (ErrorActive, ERR_CRTL, PASSIVE_RX, ErrorPassive),
            (ErrorActive, ERR_CRTL, PASSIVE_TX, ErrorPassive),
            (ErrorActive, ERR_BUSOFF, [0; 8], BusOff),
            (ErrorPassive, ERR_BUSOFF | ERR_CRTL, PASSIVE_TX, BusOff),
            (BusOff, ERR_RESTARTED, [0; 8], ErrorActive),
            (ErrorPassive, ERR_CRTL, ACTIVE, ErrorActive),
            (ErrorPassive, ERR_CRTL, WARNING, ErrorActive),
            (ErrorPassive, ERR_CRTL, OVERFLOW, ErrorPassive),
            (ErrorPassive, libc::CAN_ERR_PROT, [0; 8], ErrorPassive),
            (BusOff, libc::CAN_ERR_ACK, [0; 8], BusOff),
            // Controller bits count only with the CRTL class set.
            (ErrorActive, libc::CAN_ERR_PROT, PASSIVE_TX, ErrorActive),
        ];
        for (before, class, data, after) in cases {
            assert_eq!(
                state_after_error_frame(before, class, &data),
                after,
                "{before:?} + class {class:#x} data {data:?}"
            );
        }
        assert_eq!(
            state_after_error_frame(ErrorActive, ERR_CRTL, &[]),
            ErrorActive
        );
    }

    #[test]
    fn frames_convert_to_socketcan_unchanged() {
        use embedded_can::Frame as _;
        let std = StandardId::new(0x123).expect("valid");
        let ext = ExtendedId::new(0x1ABC_DEF0).expect("valid");
        let frames = [
            Frame::new(std, &[1, 2, 3, 4, 5, 6, 7, 8]),
            Frame::new(ext, &[9]),
            Frame::new(std, &[]),
            Frame::new_remote(std, 3),
            Frame::new_remote(ext, 0),
        ];
        for frame in frames {
            let frame = frame.expect("valid frame");
            let converted = to_socketcan(&frame);
            assert_eq!(converted.id(), frame.id());
            assert_eq!(converted.is_remote_frame(), frame.is_remote_frame());
            assert_eq!(converted.dlc(), frame.dlc());
            if !frame.is_remote_frame() {
                assert_eq!(converted.data(), frame.data());
            }
        }
    }

    #[test]
    fn filters_match_exactly_one_id() {
        let std = exact_filter(Id::Standard(StandardId::new(0x10).expect("valid")));
        let ext = exact_filter(Id::Extended(ExtendedId::new(0x10).expect("valid")));
        let passes = |filter: &CanFilter, can_id: u32| {
            let raw: &libc::can_filter = filter.as_ref();
            can_id & raw.can_mask == raw.can_id & raw.can_mask
        };
        assert!(passes(&std, 0x10));
        assert!(passes(&std, 0x10 | libc::CAN_RTR_FLAG));
        assert!(!passes(&std, 0x11));
        assert!(!passes(&std, 0x10 | libc::CAN_EFF_FLAG));
        assert!(passes(&ext, 0x10 | libc::CAN_EFF_FLAG));
        assert!(!passes(&ext, 0x10));
        assert!(!passes(&ext, 0x1000_0010 | libc::CAN_EFF_FLAG));
    }

    #[test]
    fn invalid_names_are_refused_before_touching_the_kernel() {
        let error = SocketCanBus::open("a/b", &[]).expect_err("invalid name");
        assert_eq!(
            error.to_string(),
            "invalid CAN interface name \"a/b\" (1-15 bytes, no '/', ':' or whitespace)"
        );
    }

    #[test]
    fn too_many_ids_are_refused() {
        let ids = [Id::Standard(StandardId::ZERO); MAX_RECEIVE_IDS + 1];
        let error = SocketCanBus::open("vcan0", &ids).expect_err("too many ids");
        assert_eq!(
            error.to_string(),
            "cannot open CAN interface vcan0: 513 receive IDs, the kernel allows at most 512"
        );
    }

    /// On a kernel without CAN (this project's development and CI machines)
    /// the error names the interface and the missing support; a kernel with CAN
    /// but no vcan0 names the missing interface; a host with vcan0 opens it.
    #[test]
    fn opening_vcan0_succeeds_or_fails_with_a_clear_error() {
        match SocketCanBus::open("vcan0", &[]) {
            Err(error @ OpenError::NoCanSupport { .. }) => assert_eq!(
                error.to_string(),
                "cannot open CAN interface vcan0: this kernel has no CAN support \
                 (address family not supported); load the CAN modules (modprobe can-raw) \
                 or, on a kernel built without CAN, run the vcan tests in a VM with \
                 `cargo xtask vcan-test`"
            ),
            Err(error @ OpenError::NoSuchInterface { .. }) => {
                assert_eq!(error.to_string(), "no such CAN interface 'vcan0'");
            }
            Err(error @ OpenError::Down { .. }) => {
                assert_eq!(error.to_string(), "interface vcan0 is down");
            }
            Ok(bus) => assert_eq!(bus.iface().as_str(), "vcan0"),
            Err(other) => panic!("unexpected error: {other}"),
        }
    }

    #[test]
    fn opening_a_non_can_interface_is_a_clear_error() {
        match SocketCanBus::open("lo", &[]) {
            // A kernel without CAN fails earlier; that is covered above.
            Err(OpenError::NoCanSupport { .. }) => {}
            Err(error @ OpenError::NotCan { .. }) => {
                assert_eq!(error.to_string(), "interface 'lo' is not a CAN interface");
            }
            other => panic!("unexpected result: {other:?}"),
        }
    }
}
