//! Sparse Cholesky factorisation `A = L L^T` of symmetric positive-definite matrices, on faer 0.24.
//!
//! Symbolic analysis (approximate-minimum-degree fill-reducing ordering + elimination structure) is done
//! once in [`SparseCholesky::new`]; [`SparseCholesky::refactor`] recomputes only the numeric factor for a
//! matrix with the same sparsity pattern (the curvature flow does this every step). Only the lower triangle
//! (row >= column) of the given matrix is read, so a full symmetric matrix or its lower triangle may be
//! passed; entries above the diagonal are ignored.
//!
//! Solves run sequentially (`faer::Par::Seq`) so that results are deterministic and the same natively and
//! on wasm.

use crate::error::{NumericalError, Result};
use crate::math::Real;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use nalgebra_sparse::CscMatrix;

/// A sparse Cholesky factorisation of a symmetric positive-definite #n x #n matrix.
#[derive(Debug)]
pub struct SparseCholesky {
    n: usize,
    /// Lower-triangle pattern (CSC, sorted) of the factored matrix.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// For each stored lower entry, its index in the source matrix's value array.
    source_slots: Vec<usize>,
    /// Source pattern fingerprint (full column offsets and row indices) for refactor checks.
    source_col_offsets: Vec<usize>,
    source_row_indices: Vec<usize>,
    /// Lower-triangle values (scratch, refilled on refactor).
    lower_values: Vec<Real>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<Real>,
}

fn not_pd(context: &str) -> crate::Error {
    NumericalError::NotPositiveDefinite { context: context.to_string() }.into()
}

impl SparseCholesky {
    /// Analyses and factors `a` (#n x #n, symmetric positive definite; lower triangle read).
    ///
    /// # Errors
    /// [`NumericalError::NotPositiveDefinite`] when `a` is not square, is empty, has non-finite
    /// values, or its factorisation meets a non-positive pivot.
    pub fn new(a: &CscMatrix<Real>) -> Result<Self> {
        if a.nrows() != a.ncols() {
            return Err(not_pd(&format!("matrix is {} x {}, not square", a.nrows(), a.ncols())));
        }
        let n = a.nrows();
        let (col_ptr, row_idx, source_slots) = lower_pattern(a);
        // Every column must hold its diagonal for an SPD matrix.
        for j in 0..n {
            if col_ptr[j] == col_ptr[j + 1] || row_idx[col_ptr[j]] != j {
                return Err(not_pd(&format!("missing diagonal entry {j}")));
            }
        }
        let symbolic = {
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
            factorize_symbolic_cholesky(sym, Side::Lower, SymmetricOrdering::Amd, Default::default())
                .map_err(|e| not_pd(&format!("symbolic analysis failed: {e:?}")))?
        };
        let l_len = symbolic.len_val();
        let mut this = Self {
            n,
            lower_values: vec![0.0; row_idx.len()],
            col_ptr,
            row_idx,
            source_slots,
            source_col_offsets: a.col_offsets().to_vec(),
            source_row_indices: a.row_indices().to_vec(),
            symbolic,
            l_values: vec![0.0; l_len],
        };
        this.numeric(a.values())?;
        Ok(this)
    }

    /// Recomputes the numeric factor for `a`, which must have the same sparsity pattern as the matrix
    /// given to [`SparseCholesky::new`] (the symbolic analysis is reused). If the pattern differs, a fresh
    /// analysis is done instead.
    ///
    /// # Errors
    /// [`NumericalError::NotPositiveDefinite`] when the factorisation fails; `self` then holds no valid
    /// factor until a later successful call.
    pub fn refactor(&mut self, a: &CscMatrix<Real>) -> Result<()> {
        if a.col_offsets() != self.source_col_offsets.as_slice() || a.row_indices() != self.source_row_indices.as_slice() {
            *self = Self::new(a)?;
            return Ok(());
        }
        self.numeric(a.values())
    }

    /// Recomputes the numeric factor from a new value array laid out exactly like the values of the matrix
    /// given to [`SparseCholesky::new`] (same pattern, same entry order), without building a matrix.
    ///
    /// # Errors
    /// [`NumericalError::NotPositiveDefinite`] when the length differs or the factorisation fails.
    pub fn refactor_values(&mut self, values: &[Real]) -> Result<()> {
        if values.len() != self.source_row_indices.len() {
            return Err(not_pd(&format!(
                "value array has {} entries, the pattern {}",
                values.len(),
                self.source_row_indices.len()
            )));
        }
        self.numeric(values)
    }

    fn numeric(&mut self, source_values: &[Real]) -> Result<()> {
        for (dst, &s) in self.lower_values.iter_mut().zip(&self.source_slots) {
            *dst = source_values[s];
        }
        if self.lower_values.iter().any(|v| !v.is_finite()) {
            return Err(not_pd("non-finite matrix entry"));
        }
        let par = Par::Seq;
        let req = self.symbolic.factorize_numeric_llt_scratch::<Real>(par, Default::default());
        let mut mem = MemBuffer::try_new(req).map_err(|_| not_pd("out of memory for factorisation scratch"))?;
        let sym = SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx);
        let mat = SparseColMatRef::new(sym, &self.lower_values);
        let res = self.symbolic.factorize_numeric_llt::<Real>(
            &mut self.l_values,
            mat,
            Side::Lower,
            Default::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        super::dense::clear_upper_vector_state();
        match res {
            Ok(_) => Ok(()),
            Err(e) => {
                self.l_values.iter_mut().for_each(|v| *v = Real::NAN);
                Err(not_pd(&format!("Cholesky factorisation failed: {e:?}")))
            }
        }
    }

    /// Matrix dimension #n.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Solves `A x = rhs` in place (`rhs`: #n).
    ///
    /// # Panics
    /// If `rhs.len() != self.dim()`.
    pub fn solve_in_place(&self, rhs: &mut [Real]) {
        self.solve_columns_in_place(rhs, 1);
    }

    /// Solves `A X = RHS` in place for `ncols` right-hand sides stored column-major (#n x ncols).
    ///
    /// # Panics
    /// If `rhs.len() != self.dim() * ncols`.
    pub fn solve_columns_in_place(&self, rhs: &mut [Real], ncols: usize) {
        assert_eq!(rhs.len(), self.n * ncols, "rhs must be #n x ncols column-major");
        if self.n == 0 || ncols == 0 {
            return;
        }
        let par = Par::Seq;
        let req = self.symbolic.solve_in_place_scratch::<Real>(ncols, par);
        let mut mem = MemBuffer::new(req);
        let rhs = MatMut::from_column_major_slice_mut(rhs, self.n, ncols);
        LltRef::<'_, usize, Real>::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            par,
            MemStack::new(&mut mem),
        );
        super::dense::clear_upper_vector_state();
    }
}

/// Lower triangle (row >= col) of `a` in CSC with sorted rows, and the source value slot of each entry.
fn lower_pattern(a: &CscMatrix<Real>) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let n = a.ncols();
    let offs = a.col_offsets();
    let rows = a.row_indices();
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    let mut slots = Vec::new();
    col_ptr.push(0);
    for j in 0..n {
        for k in offs[j]..offs[j + 1] {
            if rows[k] >= j {
                row_idx.push(rows[k]);
                slots.push(k);
            }
        }
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx, slots)
}
