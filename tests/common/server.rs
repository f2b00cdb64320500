//! A running `orchestrate serve` on loopback, and a plain HTTP/1.1 client for it: what the
//! service's tests and its load bench share.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};

use serde_json::Value;

/// `orchestrate --cache CACHE --set ...`, the command to add a subcommand to.
pub fn orchestrate(cache: &Path, sets: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_orchestrate"));
    command.arg("--cache").arg(cache);
    for set in sets {
        command.args(["--set", set]);
    }
    command
}

/// A command's stdout as JSON, once it has succeeded.
pub fn json_output(command: &mut Command) -> Value {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{command:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A running `orchestrate serve`, stopped (SIGTERM) when dropped.
pub struct Server {
    child: Child,
    pub addr: String,
}

impl Server {
    /// `serve` as `experiments/peg.yaml`'s policy stage for `model` (with `sets`).
    pub fn peg(cache: &Path, sets: &[&str], model: &str) -> Server {
        let mut command = orchestrate(cache, sets);
        command.args([
            "serve",
            "--experiment",
            "experiments/peg.yaml",
            "--model",
            model,
        ]);
        Server::start(command)
    }

    pub fn start(mut command: Command) -> Server {
        let mut child = command
            .args(["--port", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let ready: Value = serde_json::from_str(&line)
            .unwrap_or_else(|e| panic!("the server's first line `{line}`: {e}"));
        Server {
            child,
            addr: ready["listening"].as_str().unwrap().to_string(),
        }
    }

    /// One request on its own connection: the status and the JSON body.
    pub fn send(&self, method: &str, path: &str, body: &[u8]) -> (u16, Value) {
        send(&self.addr, method, path, body)
    }

    pub fn grasp(&self, request: &Value) -> (u16, Value) {
        self.send("POST", "/grasp", request.to_string().as_bytes())
    }

    pub fn stop(mut self) -> std::process::ExitStatus {
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        self.child.wait().unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
    }
}

/// One request on its own connection: the status (0 where the connection failed) and the JSON
/// body.
pub fn send(addr: &str, method: &str, path: &str, body: &[u8]) -> (u16, Value) {
    let Ok(mut stream) = TcpStream::connect(addr) else {
        return (0, Value::Null);
    };
    let sent = write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n",
        addr,
        body.len()
    );
    if sent.is_err() {
        return (0, Value::Null);
    }
    // The server may answer 413 before reading the body, and close.
    let _ = stream.write_all(body);
    let mut response = Vec::new();
    let _ = stream.read_to_end(&mut response);
    let text = String::from_utf8_lossy(&response);
    let status: u16 = text
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let body = text.split("\r\n\r\n").nth(1).unwrap_or_default();
    (status, serde_json::from_str(body).unwrap_or(Value::Null))
}
