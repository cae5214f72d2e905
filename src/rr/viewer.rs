//! Streaming to a running rerun viewer without ever blocking on it.
//!
//! The SDK's gRPC sink retries connecting forever and, once its queue (100
//! messages) is full, blocks the thread that logs. So (1) we check that
//! something listens at the URL before connecting, (2) [`ViewerSink`] hands
//! messages to a forwarding thread through a bounded queue and drops them
//! when the queue is full (a viewer that does not keep up) or the connection
//! is gone, and (3) flushing a stuck viewer gives up after
//! [`FLUSH_LIMIT`]. Each of those situations is reported once on stderr; the
//! run goes on. (4) Dropping the sink closes the connection gracefully: the
//! forwarding thread drops the SDK's gRPC client, which flushes and ends its
//! stream, and the drop waits for that (at most [`FLUSH_LIMIT`]), so a
//! process that exits right after closing its recording does not cut the
//! stream mid-message (which the server logs as an h2 protocol error).

use std::net::{TcpStream, ToSocketAddrs};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use re_sdk::external::re_log_types::LogMsg;
use re_sdk::external::re_uri::ProxyUri;
use re_sdk::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};

use super::RrError;

/// How long to wait for a TCP answer from the viewer before giving up.
pub const PROBE_TIMEOUT: Duration = Duration::from_millis(500);

/// How long the sink may stay connecting (queueing messages) before it
/// starts dropping them.
pub const CONNECT_GRACE: Duration = Duration::from_secs(3);

/// Parses a viewer URL such as `rerun+http://127.0.0.1:9876/proxy`.
pub fn parse_url(url: &str) -> Result<ProxyUri, RrError> {
    ProxyUri::from_str(url).map_err(|e| RrError::BadUrl {
        url: url.to_string(),
        reason: e.to_string(),
    })
}

/// Why nothing was found listening at a viewer's URL ([`probe`]).
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// The host does not resolve.
    #[error("cannot resolve {hostport}: {err}")]
    Resolve {
        /// `HOST:PORT` of the URL.
        hostport: String,
        /// The resolver's error.
        err: std::io::Error,
    },
    /// The host resolves to no address.
    #[error("{hostport} resolves to no address")]
    NoAddress {
        /// `HOST:PORT` of the URL.
        hostport: String,
    },
    /// No address accepted a TCP connection within [`PROBE_TIMEOUT`]; the
    /// last one tried.
    #[error("{addr}: {err}")]
    Connect {
        /// The address tried last.
        addr: std::net::SocketAddr,
        /// Why it refused (or did not answer).
        err: std::io::Error,
    },
}

/// Whether something accepts TCP connections at the URL's host and port.
pub fn probe(uri: &ProxyUri) -> Result<(), ProbeError> {
    let hostport = format!("{}:{}", uri.origin.format_host(), uri.origin.port);
    let addrs = match hostport.to_socket_addrs() {
        Ok(a) => a,
        Err(err) => return Err(ProbeError::Resolve { hostport, err }),
    };
    let mut last = None;
    for addr in addrs {
        match TcpStream::connect_timeout(&addr, PROBE_TIMEOUT) {
            Ok(_) => return Ok(()),
            Err(err) => last = Some(ProbeError::Connect { addr, err }),
        }
    }
    Err(last.unwrap_or(ProbeError::NoAddress { hostport }))
}

/// Messages the forwarding thread may hold before new ones are dropped.
pub const QUEUE_LEN: usize = 1024;
/// Longest wait for a viewer to take everything when flushing.
pub const FLUSH_LIMIT: Duration = Duration::from_secs(5);

enum Cmd {
    Msg(LogMsg),
    Flush(mpsc::SyncSender<Result<(), SinkFlushError>>, Duration),
}

/// A sink to a viewer that never blocks the thread that logs.
pub struct ViewerSink {
    tx: Option<mpsc::SyncSender<Cmd>>,
    /// Signalled when the forwarding thread has closed the connection.
    closed: std::sync::Mutex<Option<mpsc::Receiver<()>>>,
    shared: Arc<Shared>,
}

struct Shared {
    url: String,
    warned: AtomicBool,
}

impl Shared {
    /// Reports a problem with the viewer once per sink.
    fn warn_once(&self, why: &str) {
        if !self.warned.swap(true, Ordering::Relaxed) {
            eprintln!(
                "srcbot: rerun viewer at {}: {why}; the run goes on, the viewer misses data",
                self.url
            );
        }
    }
}

/// Why the gRPC sink cannot take messages ([`usable`]).
#[derive(Debug, thiserror::Error)]
enum Unusable {
    /// Still connecting after [`CONNECT_GRACE`].
    #[error("not connected after {} s", CONNECT_GRACE.as_secs())]
    NotConnected,
    /// The viewer closed the connection.
    #[error("connection closed")]
    Closed,
    /// The connection failed.
    #[error("connection lost ({0})")]
    Lost(re_sdk::sink::GrpcSinkConnectionFailure),
}

/// Whether the gRPC sink can take messages; `Err` says why not.
fn usable(inner: &GrpcSink) -> Result<(), Unusable> {
    match inner.status() {
        GrpcSinkConnectionState::Connected => Ok(()),
        GrpcSinkConnectionState::Connecting { started } if started.elapsed() < CONNECT_GRACE => {
            Ok(())
        }
        GrpcSinkConnectionState::Connecting { .. } => Err(Unusable::NotConnected),
        GrpcSinkConnectionState::Disconnected(Ok(())) => Err(Unusable::Closed),
        GrpcSinkConnectionState::Disconnected(Err(e)) => Err(Unusable::Lost(e)),
    }
}

impl ViewerSink {
    /// Connects (in the background) to `uri`.
    pub fn new(uri: ProxyUri) -> Self {
        let shared = Arc::new(Shared {
            url: uri.to_string(),
            warned: AtomicBool::new(false),
        });
        let (tx, rx) = mpsc::sync_channel::<Cmd>(QUEUE_LEN);
        let (closed_tx, closed_rx) = mpsc::sync_channel::<()>(1);
        let fwd = shared.clone();
        // Detached: if the viewer stalls this thread may block in the SDK
        // forever; it then ends with the process.
        let spawned = std::thread::Builder::new()
            .name("srcbot-rerun-viewer".into())
            .spawn(move || {
                let inner = GrpcSink::new(uri);
                for cmd in rx {
                    match cmd {
                        Cmd::Msg(msg) => match usable(&inner) {
                            Ok(()) => inner.send(msg),
                            Err(why) => fwd.warn_once(&why.to_string()),
                        },
                        Cmd::Flush(done, timeout) => {
                            let res = match usable(&inner) {
                                Ok(()) => inner.flush_blocking(timeout),
                                Err(_) => Ok(()),
                            };
                            done.send(res).ok();
                        }
                    }
                }
                // The sender is gone: flush, end the stream, disconnect.
                drop(inner);
                closed_tx.send(()).ok();
            });
        if let Err(e) = spawned {
            shared.warn_once(&format!("cannot start the forwarding thread ({e})"));
        }
        Self {
            tx: Some(tx),
            closed: std::sync::Mutex::new(Some(closed_rx)),
            shared,
        }
    }

    /// Queues a command; `Err(true)` when the queue is full, `Err(false)`
    /// when the forwarding thread is gone.
    fn send_cmd(&self, cmd: Cmd) -> Result<(), bool> {
        match &self.tx {
            Some(tx) => tx.try_send(cmd).map_err(|e| match e {
                mpsc::TrySendError::Full(_) => true,
                mpsc::TrySendError::Disconnected(_) => false,
            }),
            None => Err(false),
        }
    }
}

impl Drop for ViewerSink {
    /// Closes the connection gracefully (see the module docs).
    fn drop(&mut self) {
        drop(self.tx.take());
        let closed = match self.closed.get_mut() {
            Ok(c) => c.take(),
            Err(e) => e.into_inner().take(),
        };
        if let Some(closed) = closed
            && closed.recv_timeout(FLUSH_LIMIT).is_err()
        {
            self.shared
                .warn_once(&format!("did not close within {} s", FLUSH_LIMIT.as_secs()));
        }
    }
}

impl LogSink for ViewerSink {
    fn send(&self, msg: LogMsg) {
        match self.send_cmd(Cmd::Msg(msg)) {
            Ok(()) => {}
            Err(true) => self.shared.warn_once("not keeping up"),
            Err(false) => self.shared.warn_once("forwarding stopped"),
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let limit = timeout.min(FLUSH_LIMIT);
        let (done_tx, done_rx) = mpsc::sync_channel(1);
        if self.send_cmd(Cmd::Flush(done_tx, limit)).is_err() {
            self.shared.warn_once("not keeping up");
            return Ok(());
        }
        match done_rx.recv_timeout(limit) {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => {
                self.shared.warn_once(&format!("flush failed ({e})"));
                Ok(())
            }
            Err(_) => {
                self.shared.warn_once(&format!(
                    "did not take the data within {} s",
                    limit.as_secs()
                ));
                Ok(())
            }
        }
    }

    fn default_batcher_config(&self) -> re_sdk::log::ChunkBatcherConfig {
        re_sdk::log::ChunkBatcherConfig::LOW_LATENCY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A port nothing listens on is refused, naming the address tried.
    #[test]
    fn a_closed_port_is_a_refused_connection() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let uri = parse_url(&format!("rerun+http://127.0.0.1:{port}/proxy")).unwrap();
        let e = probe(&uri).unwrap_err();
        let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        assert!(
            matches!(&e, ProbeError::Connect { addr: a, err }
                if *a == addr && err.kind() == std::io::ErrorKind::ConnectionRefused),
            "{e:?}"
        );
        assert!(
            e.to_string().starts_with(&format!("127.0.0.1:{port}: ")),
            "{e}"
        );
    }

    #[test]
    fn an_unusable_sink_says_why() {
        assert_eq!(
            Unusable::NotConnected.to_string(),
            "not connected after 3 s"
        );
        assert_eq!(Unusable::Closed.to_string(), "connection closed");
    }
}
