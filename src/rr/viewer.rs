//! Streaming to a running rerun viewer without ever blocking on it.
//!
//! The SDK's gRPC sink retries connecting forever and, once its queue (100
//! messages) is full, blocks the logging thread. We therefore (1) check that
//! something listens at the URL before connecting and (2) wrap the sink so
//! that, once the connection is lost, messages are dropped instead of queued.
//! Each of those situations is reported once on stderr.

use std::net::{TcpStream, ToSocketAddrs};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rerun::external::re_log_types::LogMsg;
use rerun::external::re_uri::ProxyUri;
use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};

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

/// Whether something accepts TCP connections at the URL's host and port.
pub fn probe(uri: &ProxyUri) -> Result<(), String> {
    let hostport = format!("{}:{}", uri.origin.format_host(), uri.origin.port);
    let addrs = hostport
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve {hostport}: {e}"))?;
    let mut last = format!("{hostport} resolves to no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, PROBE_TIMEOUT) {
            Ok(_) => return Ok(()),
            Err(e) => last = format!("{a}: {e}"),
        }
    }
    Err(last)
}

/// A gRPC sink that drops messages once its connection is gone.
pub struct ViewerSink {
    inner: GrpcSink,
    url: String,
    warned: AtomicBool,
}

impl ViewerSink {
    /// Connects (in the background) to `uri`.
    pub fn new(uri: ProxyUri) -> Self {
        let url = uri.to_string();
        Self {
            inner: GrpcSink::new(uri),
            url,
            warned: AtomicBool::new(false),
        }
    }

    fn usable(&self) -> bool {
        let why = match self.inner.status() {
            GrpcSinkConnectionState::Connected => return true,
            GrpcSinkConnectionState::Connecting { started } => {
                if started.elapsed() < CONNECT_GRACE {
                    return true;
                }
                format!("not connected after {} s", CONNECT_GRACE.as_secs())
            }
            GrpcSinkConnectionState::Disconnected(Ok(())) => "closed".to_string(),
            GrpcSinkConnectionState::Disconnected(Err(e)) => e.to_string(),
        };
        if !self.warned.swap(true, Ordering::Relaxed) {
            eprintln!(
                "srcbot: lost the rerun viewer at {} ({why}); the run goes on without it",
                self.url
            );
        }
        false
    }
}

impl LogSink for ViewerSink {
    fn send(&self, msg: LogMsg) {
        if self.usable() {
            self.inner.send(msg);
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        if self.usable() {
            self.inner.flush_blocking(timeout)
        } else {
            Ok(())
        }
    }

    fn default_batcher_config(&self) -> rerun::log::ChunkBatcherConfig {
        self.inner.default_batcher_config()
    }
}
