//! The crate's error type: every public function that takes user input returns
//! `Result<_, dme::Error>`; the variants name what was wrong and where.

use thiserror::Error;

/// Problems with a set batch (offsets, widths, values).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SetError {
    /// Rows of zero width: a set batch needs at least one feature.
    #[error("the rows have no columns: a set batch needs at least one feature")]
    ZeroWidth,
    /// `offsets` was empty; it must hold `n_sets + 1` entries.
    #[error("offsets is empty: it must hold n_sets + 1 entries, starting with 0")]
    EmptyOffsets,
    /// The first offset was not zero.
    #[error("offsets[0] must be 0, found {0}")]
    FirstOffset(usize),
    /// An offset was smaller than the one before it.
    #[error("offsets decrease at index {index}: offsets[{index}] = {value} < offsets[{}] = \
        {previous}", index - 1)]
    Decreasing {
        /// The index of the offending offset.
        index: usize,
        /// Its value.
        value: usize,
        /// The value before it.
        previous: usize,
    },
    /// The last offset did not equal the number of rows.
    #[error("the last offset is {last} but the data has {rows} rows")]
    LastOffset {
        /// The last offset.
        last: usize,
        /// The number of data rows.
        rows: usize,
    },
    /// A value was NaN or infinite.
    #[error("non-finite value {value} in row {row}, column {column}")]
    NonFinite {
        /// Row of the value (in the stacked rows).
        row: usize,
        /// Column of the value.
        column: usize,
        /// The value, as f64.
        value: f64,
    },
    /// A row had the wrong number of values.
    #[error("row width {found} does not match the set dimension {expected}")]
    Width {
        /// The dimension of the batch.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// A padded tensor and its mask disagree in shape.
    #[error("mask shape {mask:?} does not match the padded tensor's first two axes {padded:?}")]
    MaskShape {
        /// `[n_sets, max_len]` of the padded tensor.
        padded: [usize; 2],
        /// Shape of the mask.
        mask: [usize; 2],
    },
}

/// Every error dme returns.
#[derive(Debug, Error)]
pub enum Error {
    /// An invalid set batch.
    #[error("invalid set batch{}: {source}", context_suffix(.context))]
    Set {
        /// Which input the batch was (empty when not known).
        context: String,
        /// What was wrong.
        #[source]
        source: SetError,
    },
    /// A network or embedding spec that cannot be built.
    #[error("invalid spec: {0}")]
    Spec(String),
    /// A spec, activation or initialiser string that does not parse.
    #[error("cannot parse {what} {text:?}: {reason}")]
    Parse {
        /// The kind of thing being parsed.
        what: &'static str,
        /// The text given.
        text: String,
        /// What was expected.
        reason: String,
    },
    /// An array of the wrong shape.
    #[error("{what}: expected shape {expected:?}, found {found:?}")]
    Shape {
        /// Which array.
        what: String,
        /// The expected shape.
        expected: Vec<usize>,
        /// The shape given.
        found: Vec<usize>,
    },
    /// Inputs that do not fit the network (count, names, batch sizes).
    #[error("input mismatch: {0}")]
    Input(String),
    /// A NaN or infinite value where finite values are required.
    #[error("non-finite value {value} in {what} at index {index}")]
    NonFinite {
        /// Which array.
        what: String,
        /// Flat index of the value.
        index: usize,
        /// The value, as f64.
        value: f64,
    },
    /// A parameter name that the network does not have.
    #[error("unknown parameter {name:?}; the network has: {known}")]
    UnknownParameter {
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// A tape used with a network other than the one that recorded it, or after the parameters
    /// changed.
    #[error("stale tape: it was recorded {0}")]
    StaleTape(&'static str),
    /// A safetensors file that does not match the network.
    #[error("safetensors: {0}")]
    Checkpoint(String),
    /// An invalid hyperparameter (optimiser settings and the like).
    #[error("invalid hyperparameter {name} = {value}: {reason}")]
    Hyperparameter {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: String,
        /// The allowed range.
        reason: &'static str,
    },
    /// A computation whose values overflow the float type although its inputs are finite: a
    /// softmax pooling whose `beta * phi` exceeds the type's range, a sum that overflows, or
    /// weights that blow up a layer. Names the set and feature when a pooling overflowed.
    #[error("non-finite result: {0}")]
    Overflow(String),
    /// A class label beyond the number of classes.
    #[error("label {label} of sample {sample} is out of range for {classes} classes")]
    Label {
        /// The row.
        sample: usize,
        /// Its label.
        label: usize,
        /// The number of classes (the logits' width).
        classes: usize,
    },
    /// A size beyond one of the documented limits of [`crate::limits`].
    #[error("{what} is {value}, beyond the limit of {limit} (dme::limits::{name})")]
    Limit {
        /// Which size.
        what: String,
        /// Its value (products of sizes are formed without wrapping).
        value: u128,
        /// The limit.
        limit: usize,
        /// The limit's name in [`crate::limits`].
        name: &'static str,
    },
    /// A network the integer path ([`crate::quant`]) cannot run, or that does not fit a
    /// target: names the layer (or set) and the figure.
    #[error("integer network: {layer}: {reason}")]
    Quantize {
        /// The layer or set, `agents.phi.0` say.
        layer: String,
        /// What does not fit, with the figure.
        reason: String,
    },
    /// File I/O.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

fn context_suffix(c: &str) -> String {
    if c.is_empty() {
        String::new()
    } else {
        format!(" {c:?}")
    }
}

impl From<SetError> for Error {
    fn from(source: SetError) -> Self {
        Error::Set { context: String::new(), source }
    }
}

/// `Result<T, dme::Error>`.
pub type Result<T> = std::result::Result<T, Error>;

/// Fails with [`Error::NonFinite`] on the first NaN or infinite value.
pub(crate) fn check_finite<F: crate::scalar::Scalar>(what: &str, xs: &[F]) -> Result<()> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => {
            Err(Error::NonFinite { what: what.to_string(), index, value: xs[index].as_f64() })
        }
    }
}
