//! The hilbench hardware layer.
//!
//! - [`frame`]: CAN and CAN FD frames, fixed size.
//! - [`bus`]: the [`bus::CanBus`] trait every transport implements.
//! - [`node`]: event-driven device nodes ([`node::BusNode`]) and their outbox.
//! - [`clock`]: monotonic and wall clocks, absolute-deadline sleep.
//! - [`timing`]: CAN frame lengths in bits and their duration on the wire.
//! - [`fault`]: fault injection between any node and any transport.
//! - [`canopen`]: CANopen (CiA 301 via canopen-rs, EDS files, CiA 402).
//! - [`transport`]: the bus backends (simulated bus, UDP host bus, kernel SocketCAN).
pub mod bus;
pub mod canopen;
pub mod clock;
pub mod devices;
pub mod fault;
pub mod frame;
pub mod node;
pub mod protocol;
pub mod timing;
pub mod transport;

pub use bus::{BusError, CanBus};
pub use frame::{CanFrame, FrameError, RxFrame, TimestampSource};
pub use node::{BusNode, Outbox};
