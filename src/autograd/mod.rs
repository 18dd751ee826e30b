//! Reverse-mode automatic differentiation on a tape.
//!
//! A [`Tape`] is a flat arena of nodes pushed in forward order; each node
//! holds its value and the [`Op`] that made it. [`Tape::backward`] is one
//! reverse loop over the arena applying the vector-Jacobian product of each
//! op. `tape.rs` holds the arena, the leaves and the reverse loop; `ops.rs`
//! holds every op: the [`Op`] enum, the forward constructors (`Tape::add`,
//! `Tape::matmul`, ...) and, after them, the one `backward_op` match with
//! each op's rule, in the same order as the table below. The two files
//! import each other (the arena stores `Op`s, the ops push onto the arena):
//! the crate's one import cycle, kept because the arena and the op table are
//! one data structure split for reading.
//!
//! Leaves say whether they need a gradient. A node needs one iff one of its
//! inputs does, so nodes on no path to a needed gradient are never visited
//! and, within a matrix product, the factor that needs no gradient gets none
//! computed: with every weight declared `requires_grad = false` and only the
//! input `x` declared true, backward computes `dL/dx` with no weight
//! gradient at all (the critics' d mean_h Q_h / d x_t in DAC).
//! [`TapeStats`] counts the products backward computed, so tests can assert
//! that pruning happened rather than trust it.
//!
//! Vector-Jacobian products, with G the incoming gradient:
//!
//! ```text
//! Y = op(A) op(B)        dA = G op(B)^T (transposed back if op(A) = A^T), dB likewise
//! Y = A + B, A - B       dA = G, dB = +-G
//! Y = A * B (elementwise) dA = G * B, dB = G * A
//! Y = X + 1 b            db = column sums of G
//! Y = X diag(g)          dX = G diag(g), dg = column sums of G * X
//! Y = mish(X)            dX = G * mish'(X)
//! Y = clip(X, lo, hi)    dX = G where lo < X < hi, else 0
//! Y = [X1 | X2 | ...]    dXk = the matching columns of G
//! Y = X[:, a..b]         dX = G in columns a..b, zero elsewhere
//! Y = X repeated n times dX = the sum of G's n row blocks
//! Y = sum X, mean X      dX = G (/ n)
//! Y = row sums / means   dX[:, j] = G[:, 0] (/ cols)
//! Y = X^2, |X|, c X      dX = 2 X G, sign(X) G, c G
//! Y = layer_norm(X)      dX = (G - mean_j G - Xhat mean_j(G Xhat)) / sigma   (per row)
//! Y = stop_grad(X)       no gradient
//! Y = relu(X)            dX = G where X > 0, else 0
//! Y = tanh(X)            dX = G (1 - Y^2)
//! Y = exp(X)             dX = G Y
//! Y = softplus(X)        dX = G sigmoid(X)       (softplus(x) = ln(1 + e^x))
//! ```

mod ops;
mod tape;

pub use ops::{Op, sigmoid, softplus};
pub use tape::{Grads, Tape, TapeStats, Var};
