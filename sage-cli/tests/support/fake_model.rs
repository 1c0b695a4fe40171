//! A loopback HTTP/1.1 server that plays an OpenAI-compatible model (canned, malformed,
//! slow and never-answering replies), shared by the client's unit tests
//! (`src/vlm/tests.rs`) and the command-line tests (`tests/it`, declared once in
//! `tests/it/main.rs`), which include this file with `#[path]`. Only 127.0.0.1 is contacted.
// Each includer uses only part of it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{Value, json};

/// How the fake model answers one request.
#[derive(Clone, Debug)]
pub enum Play {
    /// A chat completion whose content is this text.
    Answer(String),
    /// HTTP 200 with a body that is not a chat completion.
    Garbage(&'static str),
    /// An HTTP status with a body.
    Status(u16, &'static str),
    /// Wait, then answer.
    Slow(Duration, String),
    /// Read the request and never answer (the connection stays open).
    Never,
}

/// A loopback HTTP/1.1 server: answers request N with `script[N]` (the last entry
/// repeats), records the bodies it received.
pub struct FakeModel {
    /// The base URL (`http://127.0.0.1:PORT/v1`).
    pub url: String,
    hits: Arc<AtomicUsize>,
    /// The JSON bodies of the requests, in order.
    pub bodies: Arc<Mutex<Vec<Value>>>,
    /// The `Authorization` headers received.
    pub auth: Arc<Mutex<Vec<String>>>,
}

fn read_request(s: &mut TcpStream) -> Option<(Vec<String>, Vec<u8>)> {
    let mut r = BufReader::new(s.try_clone().ok()?);
    let mut headers = Vec::new();
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).ok()? == 0 {
            return None;
        }
        let line = line.trim_end().to_string();
        if line.is_empty() {
            break;
        }
        headers.push(line);
    }
    let len = headers
        .iter()
        .find_map(|h| {
            let (k, v) = h.split_once(':')?;
            k.eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse::<usize>().ok())?
        })
        .unwrap_or(0);
    let mut body = vec![0u8; len];
    r.read_exact(&mut body).ok()?;
    Some((headers, body))
}

fn respond(s: &mut TcpStream, status: u16, body: &str) {
    let _ = write!(
        s,
        "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = s.flush();
}

/// A chat completion whose content is `content`.
pub fn completion(content: &str) -> String {
    json!({"id": "x", "object": "chat.completion", "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]}).to_string()
}

impl FakeModel {
    /// Starts the server on a free port.
    pub fn start(script: Vec<Play>) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}/v1", listener.local_addr().unwrap());
        let hits = Arc::new(AtomicUsize::new(0));
        let bodies = Arc::new(Mutex::new(Vec::new()));
        let auth = Arc::new(Mutex::new(Vec::new()));
        let (hit_count, body_log, auth_log) =
            (Arc::clone(&hits), Arc::clone(&bodies), Arc::clone(&auth));
        std::thread::spawn(move || {
            let mut held = Vec::new();
            for conn in listener.incoming() {
                let Ok(mut sock) = conn else { continue };
                let Some((headers, body)) = read_request(&mut sock) else {
                    continue;
                };
                let n = hit_count.fetch_add(1, Ordering::SeqCst);
                if let Ok(v) = serde_json::from_slice::<Value>(&body) {
                    body_log.lock().unwrap().push(v);
                }
                if let Some(x) = headers
                    .iter()
                    .find(|h| h.to_ascii_lowercase().starts_with("authorization:"))
                {
                    auth_log.lock().unwrap().push(x.clone());
                }
                let play = script
                    .get(n)
                    .or(script.last())
                    .cloned()
                    .unwrap_or(Play::Never);
                match play {
                    Play::Answer(c) => respond(&mut sock, 200, &completion(&c)),
                    Play::Garbage(g) => respond(&mut sock, 200, g),
                    Play::Status(code, body) => respond(&mut sock, code, body),
                    Play::Slow(d, c) => {
                        std::thread::spawn(move || {
                            std::thread::sleep(d);
                            respond(&mut sock, 200, &completion(&c));
                        });
                    }
                    Play::Never => held.push(sock),
                }
            }
        });
        FakeModel {
            url,
            hits,
            bodies,
            auth,
        }
    }

    /// How many requests arrived so far.
    pub fn hits(&self) -> usize {
        self.hits.load(Ordering::SeqCst)
    }
}

/// Every file under `d`, recursively.
pub fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
