//! Wire messages between coordinator and workers: versioned, bincode 2 encoded, size-limited.
//!
//! A frame is two bytes of protocol version (little endian) followed by a bincode-encoded
//! [`Message`]; a frame of another version is refused before its body is read.

use serde::{Deserialize, Serialize};

/// Bumped whenever a message type changes shape (3: batched requests, typed failures; 4:
/// requests in chunks, one per slot, answered in several replies).
pub const PROTOCOL_VERSION: u16 = 4;
/// No frame may be larger than this (a job with its robot files fits well inside).
pub const MAX_FRAME_BYTES: usize = 4 << 20;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MessageError {
    #[error("frame of {0} bytes is too short to hold a protocol version")]
    Truncated(usize),
    #[error("frame of {size} bytes exceeds the limit of {limit} bytes")]
    TooLarge { size: usize, limit: usize },
    #[error("frame has protocol version {found}, this build speaks {expected}")]
    Version { found: u16, expected: u16 },
    #[error("frame does not decode: {0}")]
    Decode(String),
    #[error("frame has {0} bytes left over after its message")]
    Trailing(usize),
    #[error("message does not encode: {0}")]
    Encode(String),
}

/// A worker's self-description, answered on its hello key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerHello {
    pub worker_id: String,
    /// Evaluations the worker runs at once.
    pub slots: u32,
    /// Which physics build it runs (fitness differs between builds, so runs must not mix them).
    pub simulator: String,
}

/// Ask a worker to evaluate some genomes of one job. The evaluations come in chunks, each
/// chunk run in order on one of the worker's slots; a chunk's results go back as soon as they
/// are done, `reply_every` of them per reply (its last reply may hold fewer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRequest {
    pub run_id: String,
    /// BLAKE3 of the job text; the worker fetches the job under this digest if it has not got it.
    pub job_digest: String,
    pub evals: Vec<EvalItem>,
    /// The chunks' sizes, in order; they add up to `evals.len()`.
    pub chunks: Vec<u32>,
    pub reply_every: u32,
}

impl EvalRequest {
    /// A request of one chunk.
    pub fn one_chunk(run_id: String, job_digest: String, evals: Vec<EvalItem>) -> Self {
        let n = evals.len() as u32;
        Self {
            run_id,
            job_digest,
            evals,
            chunks: vec![n],
            reply_every: n.max(1),
        }
    }

    /// Its evaluations cut into its chunks, or what is wrong with the cut.
    pub fn chunked(&self) -> Result<Vec<&[EvalItem]>, String> {
        if self.reply_every == 0 {
            return Err("a request answered in replies of 0 results".into());
        }
        let mut rest = self.evals.as_slice();
        let mut out = Vec::with_capacity(self.chunks.len());
        for &n in &self.chunks {
            if n == 0 || n as usize > rest.len() {
                return Err(format!(
                    "chunks of {:?} evaluations in a request of {}",
                    self.chunks,
                    self.evals.len()
                ));
            }
            let (chunk, more) = rest.split_at(n as usize);
            out.push(chunk);
            rest = more;
        }
        if !rest.is_empty() {
            return Err(format!(
                "chunks of {:?} evaluations in a request of {}",
                self.chunks,
                self.evals.len()
            ));
        }
        Ok(out)
    }

    /// Adds `other`'s chunks to this request's (both to the same worker, of the same run).
    pub fn append(&mut self, other: EvalRequest) {
        self.evals.extend(other.evals);
        self.chunks.extend(other.chunks);
        self.reply_every = self.reply_every.min(other.reply_every);
    }
}

/// One evaluation of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalItem {
    /// Unique within the run; its result carries it back.
    pub eval_id: u64,
    pub genome: Vec<f64>,
    /// The evaluation's own seed (initial-state noise, sensor noise), derived from the run seed.
    pub seed: u64,
    /// The job's phase to evaluate in (its network and formula); 0 for a job without phases.
    pub phase: u32,
}

/// What one evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub fitness: f64,
    pub measurements: Vec<(String, f64)>,
    /// The simulation blew up (NaN state, bodies flying off); `fitness` is the job's worst value.
    pub exploded: bool,
    /// The fitness formula gave a value that is not a finite number (a division by zero);
    /// `fitness` is the job's worst value.
    pub not_finite: bool,
    /// Simulation steps taken.
    pub steps: u32,
}

impl Evaluation {
    /// The measurement `name`, NaN when the scene has none of that name.
    pub fn measurement(&self, name: &str) -> f64 {
        self.measurements
            .iter()
            .find(|(n, _)| n == name)
            .map_or(f64::NAN, |(_, v)| *v)
    }
}

/// What the coordinator keeps of an evaluation: the fitness and its flags (the measurements
/// stay on the worker; a replay recomputes them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    pub fitness: f64,
    pub exploded: bool,
    pub not_finite: bool,
    pub steps: u32,
}

impl From<&Evaluation> for Score {
    fn from(e: &Evaluation) -> Self {
        Score {
            fitness: e.fitness,
            exploded: e.exploded,
            not_finite: e.not_finite,
            steps: e.steps,
        }
    }
}

/// Why a worker could not make one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
pub enum EvalFailure {
    /// The evaluation returned an error (a genome that does not fit the layout, a bad network).
    #[error("evaluation failed: {0}")]
    Error(String),
    /// The evaluation panicked; the panic's message.
    #[error("evaluation panicked: {0}")]
    Panicked(String),
}

/// The answer to one [`EvalItem`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    pub eval_id: u64,
    /// Microseconds the worker spent on it (how the coordinator sizes batches and leases).
    pub micros: u64,
    pub outcome: Result<Score, EvalFailure>,
}

/// An answer to part of an [`EvalRequest`]: results of consecutive evaluations of one chunk,
/// in the request's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReply {
    pub worker_id: String,
    pub results: Vec<EvalResult>,
}

/// A job as workers receive it: its text and the simulator build it expects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobBundle {
    pub digest: String,
    pub source: String,
    /// The files the job names (its robot description), by the path the job writes.
    pub includes: crate::source::Includes,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    Hello(WorkerHello),
    Job(JobBundle),
    Evaluate(EvalRequest),
    Reply(EvalReply),
    /// A peer refuses a request (unknown run or digest, version mismatch), with the reason.
    Refused(String),
}

/// What a message is, for error messages ("a hello").
pub fn kind(m: &Message) -> &'static str {
    match m {
        Message::Hello(_) => "a hello",
        Message::Job(_) => "a job",
        Message::Evaluate(_) => "an evaluation request",
        Message::Reply(_) => "an evaluation reply",
        Message::Refused(_) => "a refusal",
    }
}

/// Bincode's limit counts decoded bytes, not the frame's: a one-byte varint counts as the 8 of
/// its `u64`, a string's length as 8. At `MAX_FRAME_BYTES` it refused frames below the frame
/// limit (a 4 MiB refusal was 6 bytes over). [`Envelope`] checks the frame's size; this only
/// bounds what decoding a frame may allocate.
const DECODED_LIMIT: usize = 8 * MAX_FRAME_BYTES;

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<DECODED_LIMIT>()
}

/// The frame format, as a type: `Envelope::encode(&msg)` / `Envelope::decode(&bytes)`.
pub struct Envelope;

impl Envelope {
    pub fn encode(message: &Message) -> Result<Vec<u8>, MessageError> {
        let mut frame = PROTOCOL_VERSION.to_le_bytes().to_vec();
        let body = bincode::serde::encode_to_vec(message, config())
            .map_err(|e| MessageError::Encode(e.to_string()))?;
        frame.extend_from_slice(&body);
        if frame.len() > MAX_FRAME_BYTES {
            return Err(MessageError::TooLarge {
                size: frame.len(),
                limit: MAX_FRAME_BYTES,
            });
        }
        Ok(frame)
    }

    pub fn decode(frame: &[u8]) -> Result<Message, MessageError> {
        if frame.len() > MAX_FRAME_BYTES {
            return Err(MessageError::TooLarge {
                size: frame.len(),
                limit: MAX_FRAME_BYTES,
            });
        }
        let Some((version, body)) = frame.split_first_chunk::<2>() else {
            return Err(MessageError::Truncated(frame.len()));
        };
        let found = u16::from_le_bytes(*version);
        if found != PROTOCOL_VERSION {
            return Err(MessageError::Version {
                found,
                expected: PROTOCOL_VERSION,
            });
        }
        let (message, used): (Message, usize) = bincode::serde::decode_from_slice(body, config())
            .map_err(|e| MessageError::Decode(e.to_string()))?;
        if used != body.len() {
            return Err(MessageError::Trailing(body.len() - used));
        }
        Ok(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request() -> Message {
        Message::Evaluate(EvalRequest::one_chunk(
            "r1".into(),
            "ab".into(),
            vec![EvalItem {
                eval_id: 7,
                genome: vec![0.5, -1.25],
                seed: 42,
                phase: 1,
            }],
        ))
    }

    #[test]
    fn a_request_is_cut_into_its_chunks_and_a_wrong_cut_is_named() {
        let Message::Evaluate(one) = request() else {
            unreachable!()
        };
        let mut two = one.clone();
        two.append(one.clone());
        assert_eq!(two.chunks, [1, 1]);
        let cut = two.chunked().unwrap();
        assert_eq!(cut.len(), 2);
        assert_eq!(cut[1], one.evals.as_slice());
        let mut wrong = two.clone();
        wrong.chunks = vec![1, 2];
        assert_eq!(
            wrong.chunked().unwrap_err(),
            "chunks of [1, 2] evaluations in a request of 2"
        );
        wrong.chunks = vec![1];
        assert!(wrong.chunked().is_err());
        wrong.chunks = vec![0, 2];
        assert!(wrong.chunked().is_err());
        two.reply_every = 0;
        assert!(two.chunked().unwrap_err().contains("replies of 0"));
    }

    #[test]
    fn round_trips() {
        let frame = Envelope::encode(&request()).unwrap();
        assert_eq!(Envelope::decode(&frame).unwrap(), request());
    }

    #[test]
    fn refuses_other_versions_truncation_garbage_and_oversize() {
        let mut frame = Envelope::encode(&request()).unwrap();
        frame[0] = frame[0].wrapping_add(1);
        assert!(matches!(
            Envelope::decode(&frame),
            Err(MessageError::Version { .. })
        ));
        let frame = Envelope::encode(&request()).unwrap();
        assert!(matches!(
            Envelope::decode(&frame[..1]),
            Err(MessageError::Truncated(1))
        ));
        assert!(matches!(
            Envelope::decode(&frame[..frame.len() - 3]),
            Err(MessageError::Decode(_))
        ));
        let mut long = frame.clone();
        long.push(0);
        assert!(matches!(
            Envelope::decode(&long),
            Err(MessageError::Trailing(1))
        ));
        let huge = vec![0u8; MAX_FRAME_BYTES + 1];
        assert!(matches!(
            Envelope::decode(&huge),
            Err(MessageError::TooLarge { .. })
        ));
        let mut garbage = PROTOCOL_VERSION.to_le_bytes().to_vec();
        garbage.extend([0xff; 64]);
        assert!(Envelope::decode(&garbage).is_err());
        let mut longer = frame.clone();
        longer.extend([0, 0, 0]);
        assert!(matches!(
            Envelope::decode(&longer),
            Err(MessageError::Trailing(3))
        ));
    }

    /// A refusal whose frame is `size` bytes: 2 of version, 1 of variant, 5 of string length
    /// (bincode's varint for lengths from 2^16 on), the rest text.
    fn refusal_of(size: usize) -> Message {
        Message::Refused("x".repeat(size - 8))
    }

    #[test]
    fn a_frame_of_exactly_the_limit_goes_through_and_one_byte_more_does_not() {
        let at_limit = refusal_of(MAX_FRAME_BYTES);
        let frame = Envelope::encode(&at_limit).unwrap();
        assert_eq!(frame.len(), MAX_FRAME_BYTES);
        assert_eq!(Envelope::decode(&frame).unwrap(), at_limit);
        assert!(matches!(
            Envelope::encode(&refusal_of(MAX_FRAME_BYTES + 1)),
            Err(MessageError::TooLarge { size, limit }) if size == MAX_FRAME_BYTES + 1 && limit == MAX_FRAME_BYTES
        ));
    }

    /// The smallest evaluation items: 4 bytes each on the wire, 28 counted by bincode's limit.
    #[test]
    fn a_frame_of_tiny_items_under_the_limit_decodes() {
        let item = EvalItem {
            eval_id: 1,
            genome: Vec::new(),
            seed: 2,
            phase: 0,
        };
        let request = Message::Evaluate(EvalRequest::one_chunk(
            "r".into(),
            "d".into(),
            vec![item; (MAX_FRAME_BYTES - 64) / 4],
        ));
        let frame = Envelope::encode(&request).unwrap();
        assert!(frame.len() <= MAX_FRAME_BYTES && frame.len() > MAX_FRAME_BYTES - 100);
        assert_eq!(Envelope::decode(&frame).unwrap(), request);
    }

    #[test]
    fn each_kind_of_message_is_named_for_error_messages() {
        let named: Vec<&str> = [
            Message::Hello(WorkerHello {
                worker_id: "w".into(),
                slots: 1,
                simulator: "s".into(),
            }),
            request(),
            Message::Refused("no".into()),
        ]
        .iter()
        .map(kind)
        .collect();
        assert_eq!(named, ["a hello", "an evaluation request", "a refusal"]);
    }
}
