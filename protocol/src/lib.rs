//! The shared language of GGE cluster: job files, trigger-network layouts, genomes and wire messages.
//!
//! Nothing here does I/O beyond reading a job file and decoding bytes; the coordinator and the
//! worker both build on these types, so a job means the same thing on every machine.
//!
//! A job is read in one direction, each module using only those above it:
//! - the texts and where their errors are: [`source`], and job files that extend others
//!   ([`extends`]);
//! - the pieces every layer shares: genes ([`gene`]), decoded networks and channels
//!   ([`network`]), fitness formulas ([`fitness`]);
//! - the tables as written: robot descriptions ([`robot`], [`urdf`], [`mjcf`], their poses in
//!   [`pose`], and a description written as MJCF by [`mjcf_export`]), the `[network]` table
//!   ([`network_spec`]), the `[ga]` table ([`ga`]), the `[trials]` table ([`trials`]);
//! - compiled from them: the unguided layout ([`unguided`]), the genome schema ([`layout`]),
//!   the scene with its robot ([`scene`]), the phases ([`phase`]);
//! - the [`job`], which compiles all of them against each other;
//! - and what travels: [`message`], [`keys`], and [`dot`] for pictures of a network.

pub mod extends;
pub mod source;

pub mod fitness;
pub mod gene;
pub mod network;

pub mod ga;
pub mod islands;
pub mod mjcf;
pub mod mjcf_export;
pub mod network_spec;
pub mod pose;
pub mod robot;
pub mod trials;
pub mod urdf;

pub mod layout;
pub mod phase;
pub mod scene;
pub mod unguided;

pub mod job;

pub mod dot;
pub mod keys;
pub mod message;

pub use dot::to_dot;
pub use fitness::{Formula, FormulaError, Measurements};
pub use gene::{GeneDef, GeneSpec, Interval};
pub use job::Job;
pub use layout::{GeneOwner, Genome, Layout, LayoutError};
pub use message::{Envelope, Message, MessageError, PROTOCOL_VERSION};
pub use network::Network;
pub use phase::{Earlier, GenePhase, Phase, PhaseError};
pub use source::{Includes, JobError, Source};
