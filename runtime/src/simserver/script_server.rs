//! Script ports (realtime 30003, secondary 30002): a script is the text
//! received until the peer closes or [`IDLE`] passes without data; the
//! connection may stay open and carry further scripts. Nothing is sent
//! back.

use std::io::{self, Read};
use std::net::{Shutdown, TcpStream};
use std::sync::Arc;
use std::time::Duration;

use super::controller::submit_script;
use super::shared::Hub;

/// Silence that ends a script.
pub(crate) const IDLE: Duration = Duration::from_millis(200);
/// Largest script kept (ur_rtde's is about 42 KB).
const MAX_SCRIPT: usize = 4 << 20;

/// Serves a realtime-port connection.
pub(crate) fn serve_realtime(hub: Arc<Hub>, stream: TcpStream) {
    serve(hub, stream, "realtime port");
}

/// Serves a secondary-port connection.
pub(crate) fn serve_secondary(hub: Arc<Hub>, stream: TcpStream) {
    serve(hub, stream, "secondary port");
}

fn serve(hub: Arc<Hub>, stream: TcpStream, port_name: &'static str) {
    let id = hub.net.register(&stream);
    let h = Arc::clone(&hub);
    let spawned = std::thread::Builder::new()
        .name("tfa-sim-script-conn".into())
        .spawn(move || {
            connection(&h, stream, port_name);
            h.net.unregister(id);
        });
    match spawned {
        Ok(handle) => hub.net.keep(handle),
        Err(_) => hub.net.unregister(id),
    }
}

fn submit(hub: &Hub, buf: &mut Vec<u8>, overflowed: &mut bool, port_name: &str) {
    if *overflowed {
        hub.event(format!(
            "{port_name}: script of more than {MAX_SCRIPT} bytes ignored"
        ));
    } else if !buf.iter().all(u8::is_ascii_whitespace) {
        let text = String::from_utf8_lossy(buf);
        submit_script(hub, &text, port_name);
    }
    buf.clear();
    *overflowed = false;
}

fn connection(hub: &Hub, mut stream: TcpStream, port_name: &str) {
    if stream.set_read_timeout(Some(IDLE)).is_err() {
        return;
    }
    let mut buf: Vec<u8> = Vec::new();
    let mut overflowed = false;
    let mut chunk = [0u8; 16384];
    while !hub.stopping() {
        match stream.read(&mut chunk) {
            Ok(0) => {
                submit(hub, &mut buf, &mut overflowed, port_name);
                break;
            }
            Ok(n) => {
                if buf.len() + n > MAX_SCRIPT {
                    overflowed = true;
                    buf.clear();
                } else if !overflowed {
                    buf.extend_from_slice(chunk.get(..n).unwrap_or(&[]));
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                if !buf.is_empty() || overflowed {
                    submit(hub, &mut buf, &mut overflowed, port_name);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => {
                submit(hub, &mut buf, &mut overflowed, port_name);
                break;
            }
        }
    }
    let _ = stream.shutdown(Shutdown::Both);
}
