//! Per-address connection slots: no single client address may hold more
//! than `max_connections_per_address` of the server's connections, so one
//! client (40 or 100 idle half-open connections) cannot starve the page for
//! everyone else (issue 25). The global limit (`max_connections`) still
//! bounds the total.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};

/// Connections held per client address, each at most `limit`.
#[derive(Debug)]
pub struct PerAddress {
    limit: usize,
    held: Arc<Mutex<HashMap<IpAddr, usize>>>,
}

/// One connection's slot for its address; given back on drop.
#[derive(Debug)]
pub struct AddressSlot {
    ip: IpAddr,
    held: Arc<Mutex<HashMap<IpAddr, usize>>>,
}

/// The address a client is counted under: an IPv4 client of an IPv6
/// socket (`::ffff:a.b.c.d`) is the IPv4 address.
pub fn client_address(ip: IpAddr) -> IpAddr {
    ip.to_canonical()
}

impl PerAddress {
    pub fn new(limit: usize) -> Self {
        PerAddress {
            limit,
            held: Arc::new(Mutex::new(HashMap::new())),
        }
    }

    /// A slot for one more connection from `ip`, or `None` when that
    /// address already holds `limit`.
    pub fn try_acquire(&self, ip: IpAddr) -> Option<AddressSlot> {
        let ip = client_address(ip);
        let mut held = self.held.lock().unwrap_or_else(|p| p.into_inner());
        let n = held.entry(ip).or_insert(0);
        if *n >= self.limit {
            return None;
        }
        *n += 1;
        Some(AddressSlot {
            ip,
            held: self.held.clone(),
        })
    }

    /// Connections held by `ip` now.
    pub fn held_by(&self, ip: IpAddr) -> usize {
        let held = self.held.lock().unwrap_or_else(|p| p.into_inner());
        held.get(&client_address(ip)).copied().unwrap_or(0)
    }
}

impl Drop for AddressSlot {
    fn drop(&mut self) {
        let mut held = self.held.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = held.get_mut(&self.ip) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                // Forget the address: the map holds only addresses connected now.
                held.remove(&self.ip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_address_gets_at_most_its_limit_and_others_are_unaffected() {
        let p = PerAddress::new(3);
        let a: IpAddr = "127.0.0.1".parse().unwrap();
        let b: IpAddr = "127.0.0.2".parse().unwrap();
        let slots: Vec<AddressSlot> = (0..3).map(|_| p.try_acquire(a).unwrap()).collect();
        assert!(p.try_acquire(a).is_none());
        // The same client over IPv6's mapped form counts as the same.
        assert!(p.try_acquire("::ffff:127.0.0.1".parse().unwrap()).is_none());
        let other = p.try_acquire(b).expect("another address has its own slots");
        assert_eq!((p.held_by(a), p.held_by(b)), (3, 1));
        drop(slots);
        assert_eq!(p.held_by(a), 0);
        assert!(p.try_acquire(a).is_some());
        drop(other);
        assert_eq!(p.held.lock().unwrap().len(), 0, "addresses are forgotten");
    }
}
