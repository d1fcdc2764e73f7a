//! Ragged set batches: the rows of all sets stacked into one matrix, plus offsets.

use crate::error::{Result, SetError};
use crate::scalar::Scalar;
use ndarray::{Array2, Array3, ArrayView2, ArrayView3, Axis};

/// A batch of sets of equal-width rows; the main input of every pooling and network.
///
/// Invariants (checked by every constructor): `offsets[0] == 0`, offsets never decrease, the
/// last offset equals the number of rows, every value is finite, rows are at least one value
/// wide, and the sizes are within [`crate::limits`] (at most `MAX_SETS` sets, `MAX_WIDTH`
/// columns and `MAX_SET_SLOTS` sets x columns).
///
/// Ragged set batches: the rows of all sets stacked into one matrix, plus offsets.
///
/// Set `s` holds rows `offsets[s]..offsets[s + 1]`; `offsets` has `n_sets + 1` entries, so the
/// number of sets is explicit and trailing empty sets are kept.
///
/// ```
/// use dme::SetBatch;
/// use ndarray::array;
/// // Two sets of 2-d points: {(1,2), (3,4)} and {} and {(5,6)}.
/// let batch = SetBatch::new(array![[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], vec![0, 2, 2, 3])?;
/// assert_eq!(batch.n_sets(), 3);
/// assert_eq!(batch.set_len(1), 0);
/// // The same batch from a padded tensor and a mask.
/// let (padded, mask) = batch.to_padded();
/// assert_eq!(dme::SetBatch::from_padded(padded.view(), mask.view())?, batch);
/// # Ok::<(), dme::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SetBatch<F> {
    data: Array2<F>,
    offsets: Vec<usize>,
}

impl<F: Scalar> SetBatch<F> {
    /// Validates and wraps stacked rows and offsets.
    pub fn new(data: Array2<F>, offsets: Vec<usize>) -> Result<Self> {
        check_offsets(&offsets, data.nrows())?;
        check_size(offsets.len() - 1, data.ncols())?;
        let data =
            if data.is_standard_layout() { data } else { data.as_standard_layout().into_owned() };
        check_values(&data)?;
        Ok(SetBatch { data, offsets })
    }

    /// Builds a batch from set lengths instead of offsets.
    pub fn from_lengths(data: Array2<F>, lengths: &[usize]) -> Result<Self> {
        let mut offsets = Vec::with_capacity(lengths.len() + 1);
        offsets.push(0);
        let mut acc = 0usize;
        for &l in lengths {
            acc += l;
            offsets.push(acc);
        }
        Self::new(data, offsets)
    }

    /// Builds a batch from one matrix per set (all with `dim` columns).
    pub fn from_sets(dim: usize, sets: &[ArrayView2<F>]) -> Result<Self> {
        check_size(sets.len(), dim)?;
        let rows: usize = sets.iter().map(|s| s.nrows()).sum();
        let mut data = Array2::zeros((rows, dim));
        let mut offsets = vec![0];
        let mut r = 0;
        for s in sets {
            if s.ncols() != dim {
                return Err(SetError::Width { expected: dim, found: s.ncols() }.into());
            }
            data.slice_mut(ndarray::s![r..r + s.nrows(), ..]).assign(s);
            r += s.nrows();
            offsets.push(r);
        }
        Self::new(data, offsets)
    }

    /// Builds a batch from a padded tensor `[n_sets, max_len, dim]` and a mask `[n_sets, max_len]`
    /// (true = a real element). Masked-out entries are ignored, whatever they hold; real
    /// elements keep their order. Gives exactly the same results as the ragged batch.
    pub fn from_padded(padded: ArrayView3<F>, mask: ArrayView2<bool>) -> Result<Self> {
        let (n, l, d) = padded.dim();
        if mask.dim() != (n, l) {
            return Err(
                SetError::MaskShape { padded: [n, l], mask: [mask.nrows(), mask.ncols()] }.into()
            );
        }
        let rows = mask.iter().filter(|&&m| m).count();
        let mut data = Vec::with_capacity(rows * d);
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for s in 0..n {
            for i in 0..l {
                if mask[[s, i]] {
                    data.extend(padded.index_axis(Axis(0), s).row(i).iter().copied());
                }
            }
            offsets.push(data.len() / d.max(1));
        }
        if d == 0 {
            // zero-width rows: count them from the mask instead of the data length
            let mut acc = 0;
            for s in 0..n {
                acc += mask.row(s).iter().filter(|&&m| m).count();
                offsets[s + 1] = acc;
            }
        }
        let data = Array2::from_shape_vec((rows, d), data).expect("row count matches the mask");
        Self::new(data, offsets)
    }

    /// A batch of `n_sets` empty sets of width `dim` (both within [`crate::limits`]).
    ///
    /// ```
    /// let b = dme::SetBatch::<f32>::empty(3, 2)?;
    /// assert_eq!((b.n_sets(), b.n_rows()), (3, 0));
    /// assert!(dme::SetBatch::<f32>::empty(usize::MAX, 1).is_err());
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn empty(n_sets: usize, dim: usize) -> Result<Self> {
        check_size(n_sets, dim)?;
        Ok(SetBatch { data: Array2::zeros((0, dim)), offsets: vec![0; n_sets + 1] })
    }

    /// The padded tensor `[n_sets, max_len, dim]` (zeros as padding) and its mask.
    pub fn to_padded(&self) -> (Array3<F>, Array2<bool>) {
        let max_len = (0..self.n_sets()).map(|s| self.set_len(s)).max().unwrap_or(0);
        let mut padded = Array3::zeros((self.n_sets(), max_len, self.dim()));
        let mut mask = Array2::from_elem((self.n_sets(), max_len), false);
        for s in 0..self.n_sets() {
            let set = self.set(s);
            for (i, row) in set.rows().into_iter().enumerate() {
                padded.index_axis_mut(Axis(0), s).row_mut(i).assign(&row);
                mask[[s, i]] = true;
            }
        }
        (padded, mask)
    }

    /// Number of sets.
    pub fn n_sets(&self) -> usize {
        self.offsets.len() - 1
    }
    /// Width of every row.
    pub fn dim(&self) -> usize {
        self.data.ncols()
    }
    /// Total number of rows (elements) over all sets.
    pub fn n_rows(&self) -> usize {
        self.data.nrows()
    }
    /// The `n_sets + 1` offsets.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }
    /// The stacked rows.
    pub fn data(&self) -> ArrayView2<'_, F> {
        self.data.view()
    }
    /// The stacked rows as one row-major slice.
    pub fn as_slice(&self) -> &[F] {
        self.data.as_slice().expect("standard layout is an invariant")
    }
    /// The rows of set `s`. Panics if `s >= n_sets()` (like slice indexing).
    pub fn set(&self, s: usize) -> ArrayView2<'_, F> {
        self.data.slice(ndarray::s![self.offsets[s]..self.offsets[s + 1], ..])
    }
    /// Number of elements of set `s`.
    pub fn set_len(&self, s: usize) -> usize {
        self.offsets[s + 1] - self.offsets[s]
    }
    /// Consumes the batch, returning rows and offsets.
    pub fn into_parts(self) -> (Array2<F>, Vec<usize>) {
        (self.data, self.offsets)
    }
    /// The sets of several batches of the same width, one after the other (for example the
    /// observations of many environments as one batch).
    pub fn concat(parts: &[&SetBatch<F>]) -> Result<Self> {
        let dim = match parts.first() {
            Some(p) => p.dim(),
            None => {
                return Err(crate::error::Error::Input(
                    "concat needs at least one set batch".into(),
                ))
            }
        };
        if let Some(p) = parts.iter().find(|p| p.dim() != dim) {
            return Err(SetError::Width { expected: dim, found: p.dim() }.into());
        }
        let rows: usize = parts.iter().map(|p| p.n_rows()).sum();
        let n_sets = parts.iter().map(|p| p.n_sets()).sum::<usize>();
        check_size(n_sets, dim)?;
        let mut data = Vec::with_capacity(rows * dim);
        let mut offsets = Vec::with_capacity(n_sets + 1);
        offsets.push(0);
        for p in parts {
            let base = *offsets.last().expect("starts with 0");
            data.extend_from_slice(p.as_slice());
            offsets.extend(p.offsets[1..].iter().map(|o| o + base));
        }
        // every part already holds the invariants, so the result does too
        Ok(SetBatch {
            data: Array2::from_shape_vec((rows, dim), data).expect("whole rows"),
            offsets,
        })
    }

    /// The sets at `indices` (in that order, repeats allowed).
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.n_sets()) {
            return Err(crate::error::Error::Input(format!(
                "set index {bad} out of range for a batch of {} sets",
                self.n_sets()
            )));
        }
        let dim = self.dim();
        check_size(indices.len(), dim)?;
        // repeated indices may ask for far more rows than the batch holds
        let rows: u128 = indices.iter().map(|&i| self.set_len(i) as u128).sum();
        crate::limits::check(
            || "the values selected (rows x dim)".into(),
            rows * dim as u128,
            crate::limits::MAX_ELEMENTS,
            "MAX_ELEMENTS",
        )?;
        let rows = rows as usize;
        let mut data = Vec::with_capacity(rows * dim);
        let mut offsets = Vec::with_capacity(indices.len() + 1);
        offsets.push(0);
        let all = self.as_slice();
        let mut acc = 0;
        for &i in indices {
            data.extend_from_slice(&all[self.offsets[i] * dim..self.offsets[i + 1] * dim]);
            acc += self.set_len(i);
            offsets.push(acc);
        }
        Ok(SetBatch {
            data: Array2::from_shape_vec((rows, dim), data).expect("whole rows"),
            offsets,
        })
    }

    /// A new batch with the same offsets and other rows of the same shape (for example
    /// a perturbed copy in a finite-difference check).
    pub fn with_data(&self, data: Array2<F>) -> Result<Self> {
        if data.dim() != self.data.dim() {
            return Err(crate::error::Error::Shape {
                what: "set batch data".into(),
                expected: vec![self.n_rows(), self.dim()],
                found: data.shape().to_vec(),
            });
        }
        Self::new(data, self.offsets.clone())
    }
}

/// Builds a batch one set at a time without intermediate matrices; what a simulator uses to
/// write observations.
///
/// ```
/// let mut b = dme::SetBatchBuilder::<f32>::new(2);
/// b.push_row(&[1.0, 2.0])?;
/// b.finish_set(); // set 0 = {(1, 2)}
/// b.finish_set(); // set 1 = {}
/// let batch = b.build()?;
/// assert_eq!(batch.offsets(), &[0, 1, 1]);
/// # Ok::<(), dme::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct SetBatchBuilder<F> {
    dim: usize,
    rows: usize,
    data: Vec<F>,
    offsets: Vec<usize>,
}

impl<F: Scalar> SetBatchBuilder<F> {
    /// An empty builder for rows of width `dim`.
    pub fn new(dim: usize) -> Self {
        SetBatchBuilder { dim, rows: 0, data: Vec::new(), offsets: vec![0] }
    }
    /// Clears all sets but keeps the allocation.
    pub fn clear(&mut self) {
        self.data.clear();
        self.rows = 0;
        self.offsets.clear();
        self.offsets.push(0);
    }
    /// Appends one element to the current set.
    pub fn push_row(&mut self, row: &[F]) -> Result<()> {
        if row.len() != self.dim {
            return Err(SetError::Width { expected: self.dim, found: row.len() }.into());
        }
        self.data.extend_from_slice(row);
        self.rows += 1;
        Ok(())
    }
    /// Closes the current set (possibly empty) and starts the next one.
    pub fn finish_set(&mut self) {
        self.offsets.push(self.rows);
    }
    /// Number of finished sets.
    pub fn n_sets(&self) -> usize {
        self.offsets.len() - 1
    }
    /// Validates and returns the batch of the finished sets (rows pushed after the last
    /// `finish_set` are left out).
    pub fn build(&self) -> Result<SetBatch<F>> {
        let rows = *self.offsets.last().expect("offsets start with 0");
        let data = Array2::from_shape_vec((rows, self.dim), self.data[..rows * self.dim].to_vec())
            .expect("whole rows");
        SetBatch::new(data, self.offsets.clone())
    }
}

fn check_offsets(offsets: &[usize], rows: usize) -> std::result::Result<(), SetError> {
    let first = *offsets.first().ok_or(SetError::EmptyOffsets)?;
    if first != 0 {
        return Err(SetError::FirstOffset(first));
    }
    for i in 1..offsets.len() {
        if offsets[i] < offsets[i - 1] {
            return Err(SetError::Decreasing {
                index: i,
                value: offsets[i],
                previous: offsets[i - 1],
            });
        }
    }
    let last = *offsets.last().unwrap();
    if last != rows {
        return Err(SetError::LastOffset { last, rows });
    }
    Ok(())
}

/// The sizes of [`crate::limits`], and rows at least one value wide.
fn check_size(n_sets: usize, dim: usize) -> Result<()> {
    use crate::limits::{check, MAX_SETS, MAX_SET_SLOTS};
    if dim == 0 {
        return Err(SetError::ZeroWidth.into());
    }
    crate::limits::width(|| "the set dimension".into(), dim)?;
    check(|| "the number of sets".into(), n_sets as u128, MAX_SETS, "MAX_SETS")?;
    check(
        || "sets x dimension".into(),
        n_sets as u128 * dim as u128,
        MAX_SET_SLOTS,
        "MAX_SET_SLOTS",
    )
}

fn check_values<F: Scalar>(data: &Array2<F>) -> std::result::Result<(), SetError> {
    let d = data.ncols();
    match data.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(SetError::NonFinite {
            row: i / d,
            column: i % d,
            value: data.iter().nth(i).unwrap().as_f64(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn rejects_bad_offsets_with_named_errors() {
        let d = array![[1.0f64], [2.0]];
        let e = SetBatch::new(d.clone(), vec![0, 2, 1, 2]).unwrap_err().to_string();
        assert!(e.contains("offsets decrease at index 2"), "{e}");
        let e = SetBatch::new(d.clone(), vec![0, 3]).unwrap_err().to_string();
        assert!(e.contains("last offset is 3 but the data has 2 rows"), "{e}");
        let e = SetBatch::new(d.clone(), vec![1, 2]).unwrap_err().to_string();
        assert!(e.contains("offsets[0] must be 0"), "{e}");
        let e = SetBatch::new(d, vec![]).unwrap_err().to_string();
        assert!(e.contains("offsets is empty"), "{e}");
        let e = SetBatch::new(array![[1.0, f64::NAN]], vec![0, 1]).unwrap_err().to_string();
        assert!(e.contains("non-finite value NaN in row 0, column 1"), "{e}");
        let e = SetBatch::new(array![[f64::INFINITY]], vec![0, 1]).unwrap_err().to_string();
        assert!(e.contains("non-finite value inf"), "{e}");
    }

    #[test]
    fn trailing_empty_sets_are_kept() {
        let b = SetBatch::new(array![[1.0f32, 2.0]], vec![0, 1, 1, 1]).unwrap();
        assert_eq!(b.n_sets(), 3);
        let (p, m) = b.to_padded();
        assert_eq!(p.dim(), (3, 1, 2));
        assert_eq!(m, array![[true], [false], [false]]);
        assert_eq!(SetBatch::from_padded(p.view(), m.view()).unwrap(), b);
    }

    #[test]
    fn padded_ignores_masked_garbage() {
        let mut p = Array3::<f64>::zeros((2, 2, 1));
        p[[0, 0, 0]] = 1.0;
        p[[0, 1, 0]] = f64::NAN;
        p[[1, 1, 0]] = 2.0;
        let m = array![[true, false], [false, true]];
        let b = SetBatch::from_padded(p.view(), m.view()).unwrap();
        assert_eq!(b.offsets(), &[0, 1, 2]);
        assert_eq!(b.data(), array![[1.0], [2.0]]);
        let bad = array![[true, false, true]];
        assert!(SetBatch::from_padded(p.view(), bad.view())
            .unwrap_err()
            .to_string()
            .contains("mask shape"));
    }

    #[test]
    fn builder_rejects_wrong_width() {
        let mut b = SetBatchBuilder::<f64>::new(3);
        assert!(b
            .push_row(&[1.0])
            .unwrap_err()
            .to_string()
            .contains("row width 1 does not match the set dimension 3"));
        b.push_row(&[1.0, 2.0, 3.0]).unwrap();
        b.finish_set();
        assert_eq!(b.build().unwrap().n_rows(), 1);
    }
}
