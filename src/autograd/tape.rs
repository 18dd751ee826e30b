//! The tape: an arena of nodes in forward order, its leaves, and the
//! reverse loop (the ops and their rules are in `ops.rs`).

use std::borrow::Cow;

use super::ops::Op;
use crate::tensor::{Float, Tensor};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Var(pub(super) usize);

impl Var {
    /// The node's position in the arena.
    pub fn index(self) -> usize {
        self.0
    }
}

pub(super) struct Node<'a, T: Float> {
    pub(super) op: Op,
    pub(super) value: Cow<'a, Tensor<T>>,
    pub(super) needs_grad: bool,
    /// Forward by-products backward needs (Mish: the derivative).
    pub(super) aux: Option<Tensor<T>>,
}

/// Counts of the work one backward pass did, for pruning tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TapeStats {
    /// Nodes whose vector-Jacobian product was applied.
    pub nodes_visited: usize,
    /// Matrix products computed for the left factor's gradient (dX = G W^T).
    pub matmul_grads_lhs: usize,
    /// Matrix products computed for the right factor's gradient (dW = X^T G).
    pub matmul_grads_rhs: usize,
}

/// The gradients one backward pass produced, indexed by [`Var`].
pub struct Grads<T: Float> {
    grads: Vec<Option<Tensor<T>>>,
    /// What backward computed.
    pub stats: TapeStats,
}

impl<T: Float> Grads<T> {
    /// The gradient of a leaf, `None` if it needs none or none reached it.
    pub fn get(&self, v: Var) -> Option<&Tensor<T>> {
        self.grads[v.0].as_ref()
    }

    /// Takes the gradient out (or `None`).
    pub fn take(&mut self, v: Var) -> Option<Tensor<T>> {
        self.grads[v.0].take()
    }

    /// Takes the gradients of `vars`, with zeros of the given shapes where
    /// no gradient reached a leaf (a parameter that did not affect the loss).
    pub fn take_or_zeros(&mut self, vars: &[Var], shapes: &[(usize, usize)]) -> Vec<Tensor<T>> {
        vars.iter()
            .zip(shapes)
            .map(|(&v, &(r, c))| self.take(v).unwrap_or_else(|| Tensor::zeros(r, c)))
            .collect()
    }
}

/// A tape of nodes, borrowing parameter tensors for its lifetime `'a`.
pub struct Tape<'a, T: Float> {
    pub(super) nodes: Vec<Node<'a, T>>,
}

impl<T: Float> Default for Tape<'_, T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<'a, T: Float> Tape<'a, T> {
    /// An empty tape.
    pub fn new() -> Self {
        Tape { nodes: Vec::new() }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the tape has no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The value of a node.
    pub fn value(&self, v: Var) -> &Tensor<T> {
        &self.nodes[v.0].value
    }

    /// Whether a node is on a path from a leaf that needs a gradient.
    pub fn needs_grad(&self, v: Var) -> bool {
        self.nodes[v.0].needs_grad
    }

    /// The op that produced a node.
    pub fn op(&self, v: Var) -> &Op {
        &self.nodes[v.0].op
    }

    pub(super) fn push(&mut self, op: Op, value: Tensor<T>, needs_grad: bool) -> Var {
        self.nodes.push(Node {
            op,
            value: Cow::Owned(value),
            needs_grad,
            aux: None,
        });
        Var(self.nodes.len() - 1)
    }

    pub(super) fn ng(&self, v: Var) -> bool {
        self.nodes[v.0].needs_grad
    }

    /// A leaf owning its value.
    pub fn leaf(&mut self, value: Tensor<T>, requires_grad: bool) -> Var {
        self.push(Op::Leaf, value, requires_grad)
    }

    /// A leaf borrowing its value (parameters: no copy).
    pub fn leaf_ref(&mut self, value: &'a Tensor<T>, requires_grad: bool) -> Var {
        self.nodes.push(Node {
            op: Op::Leaf,
            value: Cow::Borrowed(value),
            needs_grad: requires_grad,
            aux: None,
        });
        Var(self.nodes.len() - 1)
    }

    /// Reverse pass from a 1 x 1 `loss`: gradients of every leaf that needs
    /// one (intermediate gradients are dropped as soon as they are used).
    pub fn backward(&self, loss: Var) -> Grads<T> {
        let lv = self.value(loss);
        assert_eq!(lv.shape(), (1, 1), "backward: the loss must be 1 x 1");
        self.backward_from(loss, Tensor::scalar(T::ONE))
    }

    /// Reverse pass seeded with `seed` = dL/d(output) for a non-scalar output.
    pub fn backward_from(&self, output: Var, seed: Tensor<T>) -> Grads<T> {
        assert_eq!(
            seed.shape(),
            self.value(output).shape(),
            "backward: seed shape"
        );
        let mut grads: Vec<Option<Tensor<T>>> = (0..self.nodes.len()).map(|_| None).collect();
        let mut stats = TapeStats::default();
        if !self.nodes[output.0].needs_grad {
            return Grads { grads, stats };
        }
        grads[output.0] = Some(seed);
        for i in (0..=output.0).rev() {
            let node = &self.nodes[i];
            if !node.needs_grad || matches!(node.op, Op::Leaf) {
                continue;
            }
            let Some(g) = grads[i].take() else { continue };
            stats.nodes_visited += 1;
            self.backward_op(i, &g, &mut grads, &mut stats);
        }
        Grads { grads, stats }
    }

    pub(super) fn acc(&self, grads: &mut [Option<Tensor<T>>], v: Var, g: Tensor<T>) {
        debug_assert_eq!(
            g.shape(),
            self.value(v).shape(),
            "gradient shape of node {}",
            v.0
        );
        match &mut grads[v.0] {
            Some(existing) => T::k_add_assign(existing.data_mut(), g.data()),
            slot => *slot = Some(g),
        }
    }
}
