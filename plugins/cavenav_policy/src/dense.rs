//! A fully connected layer as a dfdx op: `act(concat(inputs) x W + b)`, where the concatenation
//! along features is never materialised (each input multiplies its own rows of `W`).
//!
//! `W` is `[in, out]` (Keras' `Dense.kernel`), inputs and output are `[batch, features]`.
//! The input dimension is cut into fixed chunks of rows of `W`; chunks run in parallel with
//! single-threaded GEMMs and their partial products are summed in chunk order, so results do
//! not depend on the thread count. Backward: `dx = dy W^T` per chunk (disjoint columns),
//! `db = sum_batch dy`, and `dW = x^T dy`, stored as its low-rank factors `(x, dy)` when they
//! are smaller than `W` (the SGD update then applies it as one GEMM) or else computed per chunk
//! (disjoint rows).

use std::cell::RefCell;
use std::sync::Arc;

use dfdx::prelude::{Cpu, Merge, PutTape, ReshapeTo, SplitTape, Tape, Tensor, TensorFromVec};
use dfdx::shapes::HasShape;
use rayon::prelude::*;

use crate::conv::Activation;
use crate::grad::{Factor, GradSlot};
use crate::param::{lock, Param};
use crate::pool;
use crate::sgemm::{sgemm, MatMut, MatRef};
use crate::PolicyError;

/// A runtime-shaped matrix shape `[batch, features]`.
pub type Shape2 = (usize, usize);

/// Rows of `W` per work chunk: 2048 x 128 floats is 1 MiB, a comfortable L2 working set.
const CHUNK_ROWS: usize = 2048;

/// Options of one dense op.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DenseSpec {
    /// Activation fused into the op.
    pub activation: Activation,
    /// Whether the backward pass computes the inputs' gradients (off for a layer that reads an
    /// observation directly).
    pub input_grad: bool,
}

/// One chunk of the input dimension: columns `start..start + len` of input `input`, which
/// multiply rows `w_row..w_row + len` of `W`.
#[derive(Clone, Copy, Debug)]
struct Chunk {
    input: usize,
    start: usize,
    len: usize,
    w_row: usize,
}

/// The chunks of inputs of the given widths, in `W` row order.
fn plan(widths: &[usize]) -> Vec<Chunk> {
    let mut chunks = Vec::new();
    let mut w_row = 0;
    for (input, &width) in widths.iter().enumerate() {
        let mut start = 0;
        while start < width {
            let len = CHUNK_ROWS.min(width - start);
            chunks.push(Chunk { input, start, len, w_row });
            start += len;
            w_row += len;
        }
    }
    chunks
}

thread_local! {
    /// Per-thread scratch for a chunk's input gradient, reused across calls.
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// `act(concat(inputs) x weight + bias)`: inputs `[batch, in_i]`, `weight` `[sum in_i, out]`,
/// `bias` `[out]`, output `[batch, out]`. The inputs' tapes are merged into the output's.
pub fn dense<T: Tape<f32, Cpu> + Merge<T>>(
    inputs: Vec<Tensor<Shape2, f32, Cpu, T>>,
    weight: &Param,
    bias: &Param,
    spec: &DenseSpec,
) -> Result<Tensor<Shape2, f32, Cpu, T>, PolicyError> {
    let Some(first) = inputs.first() else {
        return Err(no_input());
    };
    let batch = first.shape().0;
    let dev = first.device().clone();
    let widths: Vec<usize> = inputs.iter().map(|x| x.shape().1).collect();
    check_shapes(&widths, weight, bias)?;
    if let Some(x) = inputs.iter().find(|x| x.shape().0 != batch) {
        return Err(PolicyError::Input {
            what: "dense layer input",
            expected: format!("batch {batch} in every input"),
            found: format!("batch {}", x.shape().0),
        });
    }
    let out = bias.len();

    let mut tape = T::default();
    let mut data = Vec::with_capacity(inputs.len());
    let mut ghosts = Vec::with_capacity(inputs.len());
    for x in inputs {
        let (x, t) = x.try_contiguous()?.split_tape();
        tape = tape.merge(t);
        let mut v = pool::F32.take(x.shape().0 * x.shape().1);
        x.copy_into(&mut v);
        data.push(v);
        ghosts.push(x.ghost());
    }
    let chunks = plan(&widths);
    let rows: Vec<&[f32]> = data.iter().map(Vec::as_slice).collect();
    let relu = spec.activation == Activation::Relu;
    let y = forward_values(&rows, &widths, &chunks, batch, weight, bias, relu);
    let mask: Option<Vec<bool>> = (T::OWNS_TAPE && relu).then(|| y.iter().map(|v| *v > 0.0).collect());
    let y = dev.try_tensor_from_vec(y, (batch, out))?;

    if !T::OWNS_TAPE {
        data.into_iter().for_each(|v| pool::F32.give(v));
    } else {
        let y_ghost = y.ghost();
        let (w_values, w_grad, b_grad) = (weight.shared_values(), weight.shared_grad(), bias.shared_grad());
        let input_grad = spec.input_grad;
        tape.add_backward_op(move |grads| {
            let dout = grads.get_or_alloc_mut(&y_ghost)?;
            let dy: Vec<f32> = match &mask {
                Some(m) => dout.iter().zip(m).map(|(g, keep)| if *keep { *g } else { 0.0 }).collect(),
                None => dout.to_vec(),
            };
            let mut db = vec![0.0f32; out];
            for row in dy.chunks_exact(out) {
                for (a, g) in db.iter_mut().zip(row) {
                    *a += g;
                }
            }
            lock(&b_grad).add(&db);
            if input_grad {
                for (i, ghost) in ghosts.iter().enumerate() {
                    let dx = grads.get_or_alloc_mut(ghost)?;
                    input_gradient(dx, widths[i], &chunks, i, &w_values, &dy, batch, out);
                }
            }
            weight_gradient(&mut lock(&w_grad), data, &widths, &chunks, Arc::new(dy), batch, out);
            Ok(())
        });
    }
    Ok(y.put_tape(tape))
}

/// [`dense`] on plain buffers, for inference: `inputs` are `(values, width)`, each
/// `[batch, width]`. The same products in the same order as [`dense`] without a tape, so the
/// same bits, with no tensors and no copies of the inputs.
pub(crate) fn dense_values(
    inputs: &[(&[f32], usize)],
    batch: usize,
    weight: &Param,
    bias: &Param,
    activation: Activation,
) -> Result<Vec<f32>, PolicyError> {
    if inputs.is_empty() {
        return Err(no_input());
    }
    let widths: Vec<usize> = inputs.iter().map(|&(_, w)| w).collect();
    check_shapes(&widths, weight, bias)?;
    if let Some(&(x, w)) = inputs.iter().find(|&&(x, w)| x.len() != batch * w) {
        return Err(PolicyError::Input {
            what: "dense layer input",
            expected: format!("{batch} x {w} values"),
            found: format!("{} values", x.len()),
        });
    }
    let rows: Vec<&[f32]> = inputs.iter().map(|&(x, _)| x).collect();
    let relu = activation == Activation::Relu;
    Ok(forward_values(&rows, &widths, &plan(&widths), batch, weight, bias, relu))
}

/// The error of a dense layer given no input.
fn no_input() -> PolicyError {
    PolicyError::Input { what: "dense layer input", expected: "at least one input".into(), found: "none".into() }
}

/// Checks inputs of the given widths against `weight` `[sum widths, out]` and `bias` `[out]`.
fn check_shapes(widths: &[usize], weight: &Param, bias: &Param) -> Result<(), PolicyError> {
    let bad = |expected: String, found: String| PolicyError::Input { what: "dense layer input", expected, found };
    let total: usize = widths.iter().sum();
    let &[w_in, out] = weight.shape() else {
        return Err(bad(format!("a 2-D kernel `{}`", weight.name()), format!("{:?}", weight.shape())));
    };
    if w_in != total || bias.shape() != [out] {
        return Err(bad(
            format!(
                "{total} input features for kernel `{}` {:?} and bias {:?}",
                weight.name(),
                weight.shape(),
                bias.shape()
            ),
            format!("inputs of widths {widths:?}"),
        ));
    }
    Ok(())
}

/// `act(concat(inputs) x W + b)` (`[batch, out]`): the chunks' products, in parallel, summed
/// in chunk order.
fn forward_values(
    inputs: &[&[f32]],
    widths: &[usize],
    chunks: &[Chunk],
    batch: usize,
    weight: &Param,
    bias: &Param,
    relu: bool,
) -> Vec<f32> {
    let out = bias.len();
    let w = weight.values();
    let mut y = vec![0.0f32; batch * out];
    if let [c] = chunks {
        chunk_product(inputs[c.input], widths[c.input], batch, *c, w, out, &mut y);
    } else if !chunks.is_empty() {
        let mut partials = vec![0.0f32; chunks.len() * batch * out];
        partials.par_chunks_mut(batch * out).zip(chunks).for_each(|(part, c)| {
            chunk_product(inputs[c.input], widths[c.input], batch, *c, w, out, part);
        });
        for part in partials.chunks_exact(batch * out) {
            for (a, p) in y.iter_mut().zip(part) {
                *a += p;
            }
        }
    }
    for row in y.chunks_exact_mut(out) {
        for (v, b) in row.iter_mut().zip(bias.values()) {
            let z = *v + b;
            *v = if relu && z <= 0.0 { 0.0 } else { z };
        }
    }
    y
}

/// `dx += dy W^T` for input `input` (`dx` `[batch, width]`), chunk by chunk in parallel: each
/// chunk computes `W[chunk rows] dy^T` (`[len, batch]`) and adds its transpose into its
/// columns of `dx`.
#[allow(clippy::too_many_arguments)]
fn input_gradient(
    dx: &mut [f32],
    width: usize,
    chunks: &[Chunk],
    input: usize,
    w: &[f32],
    dy: &[f32],
    batch: usize,
    out: usize,
) {
    let mine: Vec<Chunk> = chunks.iter().copied().filter(|c| c.input == input).collect();
    let mut per_chunk: Vec<Vec<&mut [f32]>> = (0..mine.len()).map(|_| Vec::with_capacity(batch)).collect();
    for row in dx.chunks_exact_mut(width) {
        for (rows, piece) in per_chunk.iter_mut().zip(split_lengths(row, mine.iter().map(|c| c.len))) {
            rows.push(piece);
        }
    }
    per_chunk.into_par_iter().zip(&mine).for_each(|(rows, c)| {
        SCRATCH.with(|cell| {
            let mut scratch = cell.borrow_mut();
            scratch.resize(c.len * batch, 0.0);
            sgemm(
                MatMut::row_major(&mut scratch, c.len, batch),
                false,
                MatRef::row_major(&w[c.w_row * out..], c.len, out),
                MatRef::row_major(dy, batch, out).t(),
            );
            for (b, dst) in rows.into_iter().enumerate() {
                for (j, d) in dst.iter_mut().enumerate() {
                    *d += scratch[j * batch + b];
                }
            }
        });
    });
}

/// Adds `dW = x^T dy` to the weight's slot: as low-rank factors (the inputs themselves and
/// `dy`) when they are smaller than the dense gradient, else as a dense GEMM per chunk.
fn weight_gradient(
    slot: &mut GradSlot,
    data: Vec<Vec<f32>>,
    widths: &[usize],
    chunks: &[Chunk],
    dy: Arc<Vec<f32>>,
    batch: usize,
    out: usize,
) {
    let total: usize = widths.iter().sum();
    if batch * (total + out) < total * out {
        let mut row0 = 0;
        for (lhs, &rows) in data.into_iter().zip(widths) {
            slot.add_factor(Factor { row0, rows, lhs, rhs: Arc::clone(&dy) });
            row0 += rows;
        }
        return;
    }
    slot.accumulate(total * out, |dw, overwrite| {
        let pieces = split_lengths(dw, chunks.iter().map(|c| c.len * out));
        pieces.into_par_iter().zip(chunks).for_each(|(piece, c)| {
            let x = MatRef::strided(&data[c.input][c.start..], batch, c.len, widths[c.input]);
            sgemm(MatMut::row_major(piece, c.len, out), !overwrite, x.t(), MatRef::row_major(&dy, batch, out));
        });
    });
    data.into_iter().for_each(|v| pool::F32.give(v));
}

/// `dst = x[:, chunk] x W[chunk rows, :]` for one chunk (`dst` is `[batch, out]`).
fn chunk_product(x: &[f32], width: usize, batch: usize, c: Chunk, w: &[f32], out: usize, dst: &mut [f32]) {
    let lhs = MatRef::strided(&x[c.start..], batch, c.len, width);
    let rhs = MatRef::row_major(&w[c.w_row * out..], c.len, out);
    sgemm(MatMut::row_major(dst, batch, out), false, lhs, rhs);
}

/// Splits `slice` into consecutive pieces of the given lengths (which must not exceed it).
fn split_lengths(mut slice: &mut [f32], lens: impl Iterator<Item = usize>) -> Vec<&mut [f32]> {
    let mut pieces = Vec::new();
    for len in lens {
        let (head, tail) = std::mem::take(&mut slice).split_at_mut(len);
        pieces.push(head);
        slice = tail;
    }
    pieces
}

#[cfg(test)]
mod tests {
    use dfdx::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn random(len: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-64i32..=64) as f32 / 64.0).collect()
    }

    /// Forward and gradients of `sum(r * dense([a, b]))` against direct f64 formulas, with a
    /// first input wide enough to be cut into several chunks, for both gradient storages.
    #[test]
    fn two_inputs_match_direct_formulas() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (wa, wb, out) = (CHUNK_ROWS + 37, 5, 4);
        // Batch 3 stores the weight gradient as low-rank factors, batch 9 as a dense array.
        for (batch, activation) in [(3, Activation::Identity), (3, Activation::Relu), (9, Activation::Relu)] {
            let (a, b) = (random(batch * wa, &mut rng), random(batch * wb, &mut rng));
            let w = random((wa + wb) * out, &mut rng);
            let bias = random(out, &mut rng);
            let r = random(batch * out, &mut rng);
            let dev = Cpu::default();
            let at = dev.tensor_from_vec(a.clone(), (batch, wa));
            let bt = dev.tensor_from_vec(b.clone(), (batch, wb));
            let wp = Param::new("w", vec![wa + wb, out], w.clone()).unwrap();
            let bp = Param::new("b", vec![out], bias.clone()).unwrap();
            let spec = DenseSpec { activation, input_grad: true };
            let y = dense(vec![at.leaky_trace(), bt.leaky_trace()], &wp, &bp, &spec).unwrap();
            let y_values = y.retaped::<NoneTape>().as_vec();
            let grads = (y * dev.tensor_from_vec(r.clone(), (batch, out))).sum().backward();

            let x: Vec<Vec<f64>> = (0..batch)
                .map(|n| {
                    a[n * wa..(n + 1) * wa].iter().chain(&b[n * wb..(n + 1) * wb]).map(|&v| f64::from(v)).collect()
                })
                .collect();
            let (mut dw, mut db, mut dx) =
                (vec![0.0f64; w.len()], vec![0.0f64; out], vec![vec![0.0f64; wa + wb]; batch]);
            for n in 0..batch {
                for o in 0..out {
                    let z: f64 =
                        f64::from(bias[o]) + (0..wa + wb).map(|i| x[n][i] * f64::from(w[i * out + o])).sum::<f64>();
                    let yv = if activation == Activation::Relu { z.max(0.0) } else { z };
                    let got = f64::from(y_values[n * out + o]);
                    assert!((got - yv).abs() < 1e-4 * yv.abs().max(1.0), "y[{n},{o}] {got} vs {yv}");
                    let d = if activation == Activation::Relu && z <= 0.0 { 0.0 } else { f64::from(r[n * out + o]) };
                    db[o] += d;
                    for i in 0..wa + wb {
                        dw[i * out + o] += d * x[n][i];
                        dx[n][i] += d * f64::from(w[i * out + o]);
                    }
                }
            }
            let close = |what: &str, got: &[f32], want: &[f64]| {
                assert_eq!(got.len(), want.len());
                for (i, (g, w)) in got.iter().zip(want).enumerate() {
                    assert!((f64::from(*g) - w).abs() < 1e-4 * w.abs().max(1.0), "{what}[{i}]: {g} vs {w}");
                }
            };
            close("dw", &wp.grad_values().unwrap(), &dw);
            close("db", &bp.grad_values().unwrap(), &db);
            let da: Vec<f64> = dx.iter().flat_map(|row| row[..wa].to_vec()).collect();
            let dbb: Vec<f64> = dx.iter().flat_map(|row| row[wa..].to_vec()).collect();
            close("da", &grads.get(&at).as_vec(), &da);
            close("db_input", &grads.get(&bt).as_vec(), &dbb);
        }
    }

    #[test]
    fn mismatched_shapes_are_errors() {
        let dev = Cpu::default();
        let spec = DenseSpec { activation: Activation::Identity, input_grad: false };
        let w = Param::new("w", vec![4, 2], vec![0.0; 8]).unwrap();
        let b = Param::new("b", vec![2], vec![0.0; 2]).unwrap();
        let x3: Tensor<Shape2, f32, Cpu> = dev.zeros_like(&(1, 3));
        assert!(matches!(dense(vec![x3], &w, &b, &spec), Err(PolicyError::Input { .. })));
        let (x2, y2): (Tensor<Shape2, f32, Cpu>, Tensor<Shape2, f32, Cpu>) =
            (dev.zeros_like(&(1, 2)), dev.zeros_like(&(2, 2)));
        assert!(matches!(dense(vec![x2, y2], &w, &b, &spec), Err(PolicyError::Input { .. })));
        assert!(matches!(dense(Vec::<Tensor<Shape2, f32, Cpu>>::new(), &w, &b, &spec), Err(PolicyError::Input { .. })));
    }
}
