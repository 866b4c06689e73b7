//! The UDP link: datagrams of MAVLink frames to the configured ground-station address and to
//! every peer heard from in the last minute (so a ground station on another host that sends
//! first gets the telemetry too, as with ArduPilot's and PX4's UDP links).

use std::net::{SocketAddr, UdpSocket};

/// A peer is dropped after this long without a datagram.
const PEER_TIMEOUT_NS: u64 = 60_000_000_000;
const MAX_PEERS: usize = 8;

pub struct UdpLink {
    socket: UdpSocket,
    remote: SocketAddr,
    peers: Vec<(SocketAddr, u64)>,
    pub sent: u64,
    pub send_errors: u64,
}

impl UdpLink {
    pub fn open(bind: SocketAddr, remote: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            remote,
            peers: Vec::with_capacity(MAX_PEERS),
            sent: 0,
            send_errors: 0,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The next datagram, if one is waiting; its sender becomes a peer.
    pub fn receive(&mut self, buf: &mut [u8], now_ns: u64) -> Option<usize> {
        match self.socket.recv_from(buf) {
            Ok((n, from)) => {
                if let Some(peer) = self.peers.iter_mut().find(|(addr, _)| *addr == from) {
                    peer.1 = now_ns;
                } else if from != self.remote {
                    if self.peers.len() == MAX_PEERS {
                        self.peers.remove(0);
                    }
                    self.peers.push((from, now_ns));
                }
                Some(n)
            }
            Err(_) => None,
        }
    }

    /// Sends `bytes` to the ground-station address and to the peers.
    pub fn send(&mut self, bytes: &[u8], now_ns: u64) {
        self.peers
            .retain(|(_, seen)| now_ns.saturating_sub(*seen) < PEER_TIMEOUT_NS);
        let remote = self.remote;
        self.send_to(bytes, remote);
        for index in 0..self.peers.len() {
            let peer = self.peers[index].0;
            self.send_to(bytes, peer);
        }
    }

    fn send_to(&mut self, bytes: &[u8], to: SocketAddr) {
        match self.socket.send_to(bytes, to) {
            Ok(_) => self.sent += 1,
            // Nobody listening (ECONNREFUSED) is normal for UDP telemetry.
            Err(_) => self.send_errors += 1,
        }
    }
}
