//! The bus as a trait: send a frame, receive with a timeout or poll.
//!
//! Implementations: [`SocketCanTransport`] (Linux SocketCAN, e.g. `can0`) and
//! [`EmulatorTransport`] (in-process motors, fake or wall clock).

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use thiserror::Error;

use super::codec::Frame;
use super::emulator::Emulator;

/// Errors of a transport.
#[derive(Debug, Error)]
pub enum TransportError {
    /// Opening the CAN interface failed.
    #[error("cannot open CAN interface `{iface}`: {err}")]
    Open {
        /// Interface name, e.g. `can0`.
        iface: String,
        /// The OS error (in the message; not a separate source, so an error
        /// chain does not print it twice).
        err: std::io::Error,
    },
    /// A send or receive failed.
    #[error("CAN bus I/O error: {0}")]
    Io(std::io::Error),
    /// This transport is not available on this platform or build.
    #[error("transport not available: {0}")]
    Unsupported(String),
    /// The transport spec string is not understood.
    #[error(
        "bad transport spec `{0}`: expected an interface name such as `can0`, or `emulator`, `emulator:v1_62`, `emulator:v3_5`, optionally followed by `:plant=FILE.toml`"
    )]
    BadSpec(String),
    /// The emulated robot behind the emulator could not be built.
    #[error("{0}")]
    Plant(super::plant::PlantLoadError),
}

impl From<std::io::Error> for TransportError {
    fn from(e: std::io::Error) -> Self {
        TransportError::Io(e)
    }
}

/// A CAN bus endpoint. Implementations never block longer than asked.
pub trait Transport: Send {
    /// Queues one frame for sending.
    fn send(&mut self, frame: &Frame) -> Result<(), TransportError>;

    /// Receives one frame, waiting at most `timeout`. `Ok(None)` when none
    /// arrived in time. A zero timeout polls without blocking.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Frame>, TransportError>;

    /// Non-blocking poll: a frame if one is waiting.
    fn try_recv(&mut self) -> Result<Option<Frame>, TransportError> {
        self.recv_timeout(Duration::ZERO)
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, frame: &Frame) -> Result<(), TransportError> {
        (**self).send(frame)
    }
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Frame>, TransportError> {
        (**self).recv_timeout(timeout)
    }
    fn try_recv(&mut self) -> Result<Option<Frame>, TransportError> {
        (**self).try_recv()
    }
}

/// Shared handle to an emulator, so a test can drive its clock and inject
/// faults while a bridge talks to it through an [`EmulatorTransport`].
pub type SharedEmulator = Arc<Mutex<Emulator>>;

/// Locks a shared emulator, recovering from poisoning (a panicked holder
/// leaves a usable emulator behind: it holds no invariant a panic can break).
pub fn lock_emulator(emu: &SharedEmulator) -> MutexGuard<'_, Emulator> {
    emu.lock().unwrap_or_else(|e| e.into_inner())
}

#[derive(Debug, Clone, Copy)]
enum EmuClock {
    /// Time moves only when the test calls [`Emulator::advance_to`], or when
    /// `recv_timeout` waits (it then advances virtual time, not wall time).
    Manual,
    /// Emulator time is wall time since `origin`.
    Wall { origin: Instant },
}

/// In-process transport to an [`Emulator`].
#[derive(Debug, Clone)]
pub struct EmulatorTransport {
    emu: SharedEmulator,
    clock: EmuClock,
}

impl EmulatorTransport {
    /// Fake-clock transport: the caller advances the emulator explicitly.
    /// `try_recv` returns only replies due at the emulator's current time;
    /// `recv_timeout(t)` advances virtual time by at most `t` to the next
    /// due reply.
    pub fn manual(emu: SharedEmulator) -> Self {
        Self {
            emu,
            clock: EmuClock::Manual,
        }
    }

    /// Real-time transport: emulator time follows the wall clock from now on.
    pub fn realtime(emu: SharedEmulator) -> Self {
        let origin = Instant::now() - lock_emulator(&emu).now();
        Self {
            emu,
            clock: EmuClock::Wall { origin },
        }
    }

    /// The shared emulator behind this transport.
    pub fn emulator(&self) -> &SharedEmulator {
        &self.emu
    }

    fn sync_wall(&self, emu: &mut Emulator) {
        if let EmuClock::Wall { origin } = self.clock {
            emu.advance_to(origin.elapsed());
        }
    }
}

impl Transport for EmulatorTransport {
    fn send(&mut self, frame: &Frame) -> Result<(), TransportError> {
        let mut emu = lock_emulator(&self.emu);
        self.sync_wall(&mut emu);
        emu.receive(*frame);
        Ok(())
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Frame>, TransportError> {
        match self.clock {
            EmuClock::Manual => {
                let mut emu = lock_emulator(&self.emu);
                if let Some(f) = emu.pop_due_reply() {
                    return Ok(Some(f));
                }
                if timeout.is_zero() {
                    return Ok(None);
                }
                let deadline = emu.now() + timeout;
                match emu.next_reply_due() {
                    Some(due) if due <= deadline => {
                        emu.advance_to(due);
                        Ok(emu.pop_due_reply())
                    }
                    _ => {
                        emu.advance_to(deadline);
                        Ok(None)
                    }
                }
            }
            EmuClock::Wall { origin } => {
                let deadline = Instant::now() + timeout;
                loop {
                    let wait = {
                        let mut emu = lock_emulator(&self.emu);
                        emu.advance_to(origin.elapsed());
                        if let Some(f) = emu.pop_due_reply() {
                            return Ok(Some(f));
                        }
                        let now = Instant::now();
                        if now >= deadline {
                            return Ok(None);
                        }
                        let until_deadline = deadline - now;
                        match emu.next_reply_due() {
                            Some(due) => due.saturating_sub(emu.now()).min(until_deadline),
                            None => until_deadline,
                        }
                    };
                    std::thread::sleep(wait.max(Duration::from_micros(50)));
                }
            }
        }
    }
}

#[cfg(target_os = "linux")]
pub use socketcan_impl::SocketCanTransport;

#[cfg(target_os = "linux")]
mod socketcan_impl {
    use std::time::Duration;

    use socketcan::{
        CanFrame, CanSocket, EmbeddedFrame, Id, ShouldRetry, Socket, SocketOptions, StandardId,
    };

    use super::{Transport, TransportError};
    use crate::hw::codec::Frame;

    /// Linux SocketCAN transport (classic CAN, raw socket).
    #[derive(Debug)]
    pub struct SocketCanTransport {
        socket: CanSocket,
        iface: String,
    }

    impl SocketCanTransport {
        /// Opens a CAN interface by name, e.g. `can0` or `vcan0`. Error frames
        /// are not delivered; the socket does not receive its own frames.
        pub fn open(iface: &str) -> Result<Self, TransportError> {
            let open_err = |err| TransportError::Open {
                iface: iface.to_owned(),
                err,
            };
            let socket = CanSocket::open(iface).map_err(open_err)?;
            socket.set_error_filter_drop_all().map_err(open_err)?;
            socket
                .set_write_timeout(Duration::from_millis(5))
                .map_err(open_err)?;
            Ok(Self {
                socket,
                iface: iface.to_owned(),
            })
        }

        /// The interface name.
        pub fn iface(&self) -> &str {
            &self.iface
        }
    }

    fn to_frame(f: &CanFrame) -> Option<Frame> {
        let CanFrame::Data(_) = f else {
            return None;
        };
        let Id::Standard(sid) = f.id() else {
            return None;
        };
        let mut data = [0u8; 8];
        let src = f.data();
        let n = src.len().min(8);
        data[..n].copy_from_slice(&src[..n]);
        Some(Frame::new(sid.as_raw(), data))
    }

    impl Transport for SocketCanTransport {
        fn send(&mut self, frame: &Frame) -> Result<(), TransportError> {
            let id = StandardId::new(frame.id).ok_or_else(|| {
                TransportError::Io(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("ID 0x{:X} is not a standard 11-bit ID", frame.id),
                ))
            })?;
            let can = CanFrame::new(id, &frame.data).ok_or_else(|| {
                TransportError::Io(std::io::Error::other("cannot build CAN frame"))
            })?;
            self.socket.write_frame(&can)?;
            Ok(())
        }

        fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Frame>, TransportError> {
            // Skip remote/extended frames without waiting again for them.
            let mut wait = timeout;
            for _ in 0..64 {
                match self.socket.read_frame_timeout(wait) {
                    Ok(f) => {
                        if let Some(frame) = to_frame(&f) {
                            return Ok(Some(frame));
                        }
                        wait = Duration::ZERO;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.should_retry() => {
                        return Ok(None);
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            Ok(None)
        }
    }
}
