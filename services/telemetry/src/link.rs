//! The UDP link: datagrams of MAVLink frames to the configured ground-station address and to
//! the peers heard from in the last minute (so a ground station on another host that sends
//! first gets the telemetry too, as with ArduPilot's and PX4's UDP links).
//!
//! Who becomes a peer is the shell's choice ([`UdpLink::note_peer`]): with signing, only a
//! source that sent a frame with a valid signature, so a spoofed datagram neither gets the
//! telemetry nor pushes the real ground station out of the table.

use std::net::{SocketAddr, UdpSocket};

/// A peer is dropped after this long without a datagram.
const PEER_TIMEOUT_NS: u64 = 60_000_000_000;
pub const MAX_PEERS: usize = 8;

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

    /// The next datagram, if one is waiting: its length and its source.
    pub fn receive(&mut self, buf: &mut [u8]) -> Option<(usize, SocketAddr)> {
        self.socket.recv_from(buf).ok()
    }

    /// `from` sent something the shell trusts at `now_ns`: it gets the telemetry for the
    /// next minute. A full table forgets the peer heard from longest ago; the configured
    /// remote is always sent to and never takes a slot.
    pub fn note_peer(&mut self, from: SocketAddr, now_ns: u64) {
        if from == self.remote {
            return;
        }
        if let Some(peer) = self.peers.iter_mut().find(|(addr, _)| *addr == from) {
            peer.1 = now_ns;
            return;
        }
        if self.peers.len() == MAX_PEERS
            && let Some(oldest) = (0..self.peers.len()).min_by_key(|&i| self.peers[i].1)
        {
            self.peers.swap_remove(oldest);
        }
        self.peers.push((from, now_ns));
    }

    /// The peers that get the telemetry now.
    pub fn peers(&self) -> impl Iterator<Item = SocketAddr> + '_ {
        self.peers.iter().map(|(addr, _)| *addr)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_table_forgets_the_peer_heard_longest_ago_and_never_the_remote() {
        let remote: SocketAddr = "127.0.0.1:14550".parse().unwrap();
        let mut link = UdpLink::open("127.0.0.1:0".parse().unwrap(), remote).unwrap();
        let gcs: SocketAddr = "127.0.0.1:40000".parse().unwrap();
        link.note_peer(remote, 0);
        link.note_peer(gcs, 1);
        for i in 0..MAX_PEERS as u16 - 1 {
            link.note_peer(SocketAddr::from(([127, 0, 0, 2], 50_000 + i)), 2);
        }
        assert_eq!(link.peers().count(), MAX_PEERS);
        assert!(!link.peers().any(|p| p == remote));
        // The ground station speaks again, then one more stranger arrives: a stranger goes.
        link.note_peer(gcs, 3);
        link.note_peer(SocketAddr::from(([127, 0, 0, 3], 1)), 4);
        assert_eq!(link.peers().count(), MAX_PEERS);
        assert!(link.peers().any(|p| p == gcs));
    }
}
