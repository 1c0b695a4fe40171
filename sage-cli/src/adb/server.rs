//! A client of the adb server (the host side, `adb start-server`, port 5037): the
//! "smart socket" protocol of AOSP `SERVICES.TXT`. A request is a 4-hex-digit length and
//! the service name; the answer is `OKAY` or `FAIL` plus a length-prefixed message.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

/// What went wrong talking to the adb server.
#[derive(Debug, thiserror::Error)]
pub enum AdbError {
    /// The server could not be reached (not running, wrong port).
    #[error("cannot reach the adb server at {addr}: {source}")]
    Connect {
        /// Server address.
        addr: SocketAddr,
        /// The socket error.
        source: std::io::Error,
    },
    /// The server or the device refused a request (`FAIL`).
    #[error("adb refused `{service}`: {message}")]
    Refused {
        /// The request, with any secret-free text only.
        service: String,
        /// The server's message (`device 'X' not found`, `device offline`, ...).
        message: String,
    },
    /// The connection broke or timed out mid-request.
    #[error("adb request `{service}` failed: {source}")]
    Io {
        /// The request.
        service: String,
        /// The socket error.
        source: std::io::Error,
    },
    /// A command's reply grew past its cap, or took longer than its deadline (a peer
    /// that streams without end).
    #[error("adb request `{service}`: {what}: stopped reading")]
    TooLarge {
        /// The request.
        service: String,
        /// What was exceeded (`reply longer than N bytes`, `no end after S s`).
        what: String,
    },
    /// The server answered something that is not the protocol.
    #[error("adb request `{service}`: unexpected answer {answer:?}")]
    Protocol {
        /// The request.
        service: String,
        /// The first bytes of the answer.
        answer: String,
    },
}

impl AdbError {
    /// Whether a retry may help: timeouts, broken connections and an offline device
    /// are transient; an unknown serial is not.
    pub fn is_transient(&self) -> bool {
        match self {
            AdbError::Connect { .. } | AdbError::Protocol { .. } | AdbError::TooLarge { .. } => {
                false
            }
            AdbError::Io { .. } => true,
            AdbError::Refused { message, .. } => {
                message.contains("offline")
                    || message.contains("connecting")
                    || message.contains("authorizing")
            }
        }
    }
}

/// The adb server to talk to.
#[derive(Debug, Clone)]
pub struct AdbServer {
    addr: SocketAddr,
    timeout: Duration,
    /// Cap on the bytes of one command's reply ([`AdbServer::run`]).
    max_reply: usize,
    /// Cap on the time one command's reply takes to end.
    reply_deadline: Duration,
}

/// Default cap on one command's reply: a uiautomator dump is at most 64 MiB
/// (`ParseLimits::max_bytes`), a PNG screenshot of a 4K screen far less.
pub const MAX_ADB_REPLY_BYTES: usize = 64 << 20;

/// Default cap on the time one command's reply takes to end: a slow phone dumps its
/// screen in a few seconds; a peer that trickles bytes is cut off here (it was 120 s,
/// which let a trickling server hold `sage explore` for minutes).
pub const ADB_REPLY_DEADLINE: Duration = Duration::from_secs(30);

impl AdbServer {
    /// The server named by `ADB_SERVER_SOCKET=tcp:HOST:PORT` or
    /// `ANDROID_ADB_SERVER_PORT`, the variables the `adb` executable reads, else
    /// 127.0.0.1:5037.
    pub fn from_env() -> Self {
        let from_socket = std::env::var("ADB_SERVER_SOCKET")
            .ok()
            .and_then(|s| s.strip_prefix("tcp:").map(str::to_string))
            .and_then(|s| s.to_socket_addrs().ok()?.next());
        let from_port = std::env::var("ANDROID_ADB_SERVER_PORT")
            .ok()
            .and_then(|p| p.trim().parse::<u16>().ok())
            .map(|p| SocketAddr::from(([127, 0, 0, 1], p)));
        let addr = from_socket
            .or(from_port)
            .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 5037)));
        AdbServer::new(addr)
    }

    /// The server at `addr`, with a 30 s timeout per request.
    pub fn new(addr: SocketAddr) -> Self {
        AdbServer {
            addr,
            timeout: Duration::from_secs(30),
            max_reply: MAX_ADB_REPLY_BYTES,
            reply_deadline: ADB_REPLY_DEADLINE,
        }
    }

    /// The same server with other caps on one command's reply: at most `max_bytes`
    /// bytes, ended within `deadline`.
    // The binary runs with the defaults; tests set small caps.
    #[cfg_attr(not(test), allow(dead_code))]
    pub fn with_reply_caps(mut self, max_bytes: usize, deadline: Duration) -> Self {
        self.max_reply = max_bytes;
        self.reply_deadline = deadline;
        self
    }

    /// The server address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    fn open(&self) -> Result<TcpStream, AdbError> {
        let s =
            TcpStream::connect_timeout(&self.addr, Duration::from_secs(5)).map_err(|source| {
                AdbError::Connect {
                    addr: self.addr,
                    source,
                }
            })?;
        let io = |source| AdbError::Io {
            service: "connect".into(),
            source,
        };
        s.set_read_timeout(Some(self.timeout)).map_err(io)?;
        s.set_write_timeout(Some(self.timeout)).map_err(io)?;
        let _ = s.set_nodelay(true);
        Ok(s)
    }

    /// Sends one request on `s` and reads `OKAY` (or the `FAIL` message).
    fn request(s: &mut TcpStream, service: &str) -> Result<(), AdbError> {
        let io = |source| AdbError::Io {
            service: service.to_string(),
            source,
        };
        s.write_all(format!("{:04x}{service}", service.len()).as_bytes())
            .map_err(io)?;
        let mut status = [0u8; 4];
        s.read_exact(&mut status).map_err(io)?;
        match &status {
            b"OKAY" => Ok(()),
            b"FAIL" => {
                let message = read_length_prefixed(s).map_err(io)?;
                Err(AdbError::Refused {
                    service: service.to_string(),
                    message,
                })
            }
            other => Err(AdbError::Protocol {
                service: service.to_string(),
                answer: String::from_utf8_lossy(other).into_owned(),
            }),
        }
    }

    /// A `host:` query answered with one length-prefixed string (`host:version`,
    /// `host:devices`, `host:connect:ADDR`).
    pub fn host_query(&self, service: &str) -> Result<String, AdbError> {
        let mut s = self.open()?;
        Self::request(&mut s, service)?;
        read_length_prefixed(&mut s).map_err(|source| AdbError::Io {
            service: service.to_string(),
            source,
        })
    }

    /// `adb connect ADDR`: asks the server to connect to a device over TCP. Returns
    /// the server's message (`connected to ...`, `already connected to ...`); a
    /// `failed to connect` message is an error.
    pub fn connect_device(&self, addr: &str) -> Result<String, AdbError> {
        let service = format!("host:connect:{addr}");
        let msg = self.host_query(&service)?;
        if msg.contains("failed") || msg.contains("cannot") || msg.contains("unable") {
            return Err(AdbError::Refused {
                service,
                message: msg,
            });
        }
        Ok(msg)
    }

    /// `adb disconnect ADDR`: drops the server's transport to a network device (one
    /// left offline when the device went away), so that a later connect starts afresh.
    pub fn disconnect_device(&self, addr: &str) -> Result<String, AdbError> {
        self.host_query(&format!("host:disconnect:{addr}"))
    }

    /// The state of `serial` (`device`, `offline`, `unauthorized`, ...), `None` when
    /// the server does not list it.
    pub fn device_state(&self, serial: &str) -> Result<Option<String>, AdbError> {
        let list = self.host_query("host:devices")?;
        Ok(list.lines().find_map(|l| {
            let mut it = l.split_whitespace();
            (it.next()? == serial).then(|| it.next().unwrap_or("").to_string())
        }))
    }

    /// Runs `service` (`shell:CMD`, `exec:CMD`) on device `serial` and returns all it
    /// printed, until the device closes the stream.
    pub fn run(&self, serial: &str, service: &str) -> Result<Vec<u8>, AdbError> {
        let mut s = self.open()?;
        Self::request(&mut s, &format!("host:transport:{serial}"))?;
        Self::request(&mut s, service)?;
        // Read in chunks, never past the cap or the deadline: a peer that streams
        // without end is stopped with an error naming the command.
        let started = std::time::Instant::now();
        let mut out = Vec::new();
        let mut chunk = vec![0u8; 1 << 16];
        loop {
            let n = match s.read(&mut chunk) {
                Ok(0) => return Ok(out),
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(AdbError::Io {
                        service: service.to_string(),
                        source,
                    });
                }
            };
            if out.len() + n > self.max_reply {
                return Err(AdbError::TooLarge {
                    service: service.to_string(),
                    what: format!(
                        "reply from {} longer than {} bytes",
                        self.addr, self.max_reply
                    ),
                });
            }
            out.extend_from_slice(&chunk[..n]);
            if started.elapsed() > self.reply_deadline {
                return Err(AdbError::TooLarge {
                    service: service.to_string(),
                    what: format!(
                        "reply from {} not ended after {:.1} s",
                        self.addr,
                        self.reply_deadline.as_secs_f64()
                    ),
                });
            }
        }
    }

    /// `shell:CMD` (legacy shell: the command line goes to the device's `sh -c`).
    pub fn shell(&self, serial: &str, cmd: &str) -> Result<String, AdbError> {
        let out = self.run(serial, &format!("shell:{cmd}"))?;
        Ok(String::from_utf8_lossy(&out).into_owned())
    }

    /// `exec:CMD`: raw output with no pty, so binary output (PNG) arrives uncorrupted.
    pub fn exec(&self, serial: &str, cmd: &str) -> Result<Vec<u8>, AdbError> {
        self.run(serial, &format!("exec:{cmd}"))
    }
}

/// Reads a 4-hex-digit length and that many bytes.
fn read_length_prefixed(s: &mut impl Read) -> std::io::Result<String> {
    let mut len = [0u8; 4];
    s.read_exact(&mut len)?;
    let n = std::str::from_utf8(&len)
        .ok()
        .and_then(|t| usize::from_str_radix(t, 16).ok())
        .ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("bad length prefix {:?}", String::from_utf8_lossy(&len)),
            )
        })?;
    let mut buf = vec![0u8; n];
    s.read_exact(&mut buf)?;
    Ok(String::from_utf8_lossy(&buf).into_owned())
}

/// Repairs the output of a legacy `shell:` stream on old devices (Android 6 and
/// earlier), whose pty turned every `\n` into `\r\n`: used for binary output only
/// when `exec:` is not available.
pub fn undo_crlf(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'\r' && bytes.get(i + 1) == Some(&b'\n') {
            out.push(b'\n');
            i += 2;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A one-connection fake adb server: answers requests from a script.
    fn fake(script: Vec<(&'static str, Vec<u8>)>) -> AdbServer {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        std::thread::spawn(move || {
            let (mut s, _) = l.accept().unwrap();
            for (want, answer) in script {
                let mut len = [0u8; 4];
                s.read_exact(&mut len).unwrap();
                let n = usize::from_str_radix(std::str::from_utf8(&len).unwrap(), 16).unwrap();
                let mut req = vec![0u8; n];
                s.read_exact(&mut req).unwrap();
                assert_eq!(String::from_utf8(req).unwrap(), want);
                s.write_all(&answer).unwrap();
            }
        });
        AdbServer {
            timeout: Duration::from_secs(2),
            ..AdbServer::new(addr)
        }
    }

    /// A server that answers `host:transport:X` and `shell:CMD` with OKAY, then sends
    /// `chunk` after every `pause` until the client hangs up.
    fn streaming(chunk: Vec<u8>, pause: Duration) -> SocketAddr {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        std::thread::spawn(move || {
            let Ok((mut s, _)) = l.accept() else { return };
            let mut buf = [0u8; 512];
            for _ in 0..2 {
                let mut len = [0u8; 4];
                if s.read_exact(&mut len).is_err() {
                    return;
                }
                let n = usize::from_str_radix(std::str::from_utf8(&len).unwrap(), 16).unwrap();
                if s.read_exact(&mut buf[..n]).is_err() || s.write_all(b"OKAY").is_err() {
                    return;
                }
            }
            while s.write_all(&chunk).is_ok() {
                std::thread::sleep(pause);
            }
        });
        addr
    }

    /// A server that answers one `shell:` request with endless bytes.
    fn endless() -> SocketAddr {
        streaming(vec![b'x'; 1 << 16], Duration::ZERO)
    }

    #[test]
    fn an_endless_reply_is_stopped_at_its_cap_naming_the_command() {
        let srv = AdbServer::new(endless()).with_reply_caps(1 << 20, Duration::from_secs(30));
        let e = srv.shell("emu", "uiautomator dump").unwrap_err();
        assert!(matches!(e, AdbError::TooLarge { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains("uiautomator dump") && msg.contains("longer than 1048576 bytes"),
            "{msg}"
        );
        assert!(!e.is_transient());
    }

    /// A server that answers one `shell:` request with a byte every 20 ms, forever.
    fn trickle() -> SocketAddr {
        streaming(b"<".to_vec(), Duration::from_millis(20))
    }

    // Held out from issue 20: a peer that trickles bytes (never idle long enough for the
    // socket timeout) is stopped at the reply deadline, which is short by default.
    #[test]
    fn a_trickling_reply_is_stopped_at_its_deadline_and_the_default_is_short() {
        let srv = AdbServer::new(trickle()).with_reply_caps(usize::MAX, Duration::from_millis(300));
        let t = std::time::Instant::now();
        let e = srv.shell("emu", "uiautomator dump").unwrap_err();
        assert!(e.to_string().contains("not ended after 0.3 s"), "{e}");
        assert!(t.elapsed() < Duration::from_secs(5));
        let default = AdbServer::new(SocketAddr::from(([127, 0, 0, 1], 9)));
        assert!(default.reply_deadline <= Duration::from_secs(30));
    }

    #[test]
    fn an_endless_reply_is_stopped_at_its_deadline() {
        let srv = AdbServer::new(endless()).with_reply_caps(usize::MAX, Duration::from_millis(200));
        let e = srv.exec("emu", "screencap -p").unwrap_err();
        assert!(e.to_string().contains("not ended after 0.2 s"), "{e}");
    }

    #[test]
    fn shell_through_transport() {
        let mut out = b"OKAY".to_vec();
        out.extend_from_slice(b"hello\n");
        let srv = fake(vec![
            ("host:transport:emu", b"OKAY".to_vec()),
            ("shell:echo hello", out),
        ]);
        assert_eq!(srv.shell("emu", "echo hello").unwrap(), "hello\n");
    }

    #[test]
    fn fail_message_is_reported() {
        let srv = fake(vec![(
            "host:transport:nope",
            b"FAIL0017device 'nope' not found".to_vec(),
        )]);
        let e = srv.shell("nope", "ls").unwrap_err();
        assert!(e.to_string().contains("device 'nope' not found"), "{e}");
        assert!(!e.is_transient());
    }

    #[test]
    fn connect_and_devices() {
        let srv = fake(vec![(
            "host:connect:127.0.0.1:5555",
            b"OKAY001bconnected to 127.0.0.1:5555".to_vec(),
        )]);
        assert_eq!(
            srv.connect_device("127.0.0.1:5555").unwrap(),
            "connected to 127.0.0.1:5555"
        );
        let srv = fake(vec![(
            "host:devices",
            b"OKAY002c127.0.0.1:5555\tdevice\nemulator-5554\toffline\n".to_vec(),
        )]);
        assert_eq!(
            srv.device_state("127.0.0.1:5555").unwrap().as_deref(),
            Some("device")
        );
    }

    #[test]
    fn crlf_repair() {
        assert_eq!(undo_crlf(b"\x89PNG\r\n\x1a\r\n\r"), b"\x89PNG\n\x1a\n\r");
    }
}
