//! Time synchronisation: sensor clocks onto the host clock.
