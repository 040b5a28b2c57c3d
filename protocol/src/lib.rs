//! The shared language of GGE cluster: job files, trigger-network layouts, genomes and wire messages.
//!
//! Nothing here does I/O beyond reading a job file and decoding bytes; the coordinator and the
//! worker both build on these types, so a job means the same thing on every machine.

pub mod dot;
pub mod fitness;
pub mod gene;
pub mod job;
pub mod keys;
pub mod layout;
pub mod message;
pub mod network;
pub mod phase;
pub mod robot;
pub mod scene;
pub mod unguided;

pub use dot::to_dot;
pub use fitness::{Formula, FormulaError, Measurements};
pub use gene::{GeneDef, GeneSpec, Interval};
pub use job::{Includes, Job, JobError};
pub use layout::{GeneOwner, Genome, Layout, LayoutError};
pub use message::{Envelope, Message, MessageError, PROTOCOL_VERSION};
pub use network::Network;
pub use phase::{Earlier, GenePhase, Phase, PhaseError};
