//! The conv op against a direct f64 convolution: forward values, and gradients against central
//! finite differences (small shapes) and against the direct gradient formulas (shapes that span
//! several work blocks, with partial last blocks).

use dfdx::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::param::Param;

/// A test case: batch and input shape, filters, spec.
struct Case {
    batch: usize,
    input: (usize, usize, usize),
    filters: usize,
    spec: Conv2dSpec,
}

fn spec(kernel: usize, stride: usize, padding: Padding, activation: Activation) -> Conv2dSpec {
    Conv2dSpec { kernel, stride, padding, activation, input_grad: true }
}

fn random(len: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    // Values on a 1/64 grid, exactly representable in f32, so f32 and f64 see the same data.
    (0..len).map(|_| f64::from(rng.random_range(-64i32..=64)) / 64.0).collect()
}

/// Direct convolution in f64: returns the output (after activation) and the pre-activation.
fn naive_forward(g: &ConvGeometry, act: Activation, x: &[f64], w: &[f64], b: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut pre = vec![0.0; g.batch * g.out_sample_len()];
    for n in 0..g.batch {
        for oy in 0..g.out_h {
            for ox in 0..g.out_w {
                for co in 0..g.out_c {
                    let mut acc = b[co];
                    for ky in 0..g.kernel {
                        for kx in 0..g.kernel {
                            let iy = (oy * g.stride + ky) as isize - g.pad_top as isize;
                            let ix = (ox * g.stride + kx) as isize - g.pad_left as isize;
                            if iy < 0 || ix < 0 || iy >= g.in_h as isize || ix >= g.in_w as isize {
                                continue;
                            }
                            for ci in 0..g.in_c {
                                let xv = x[((n * g.in_h + iy as usize) * g.in_w + ix as usize) * g.in_c + ci];
                                acc += xv * w[((ky * g.kernel + kx) * g.in_c + ci) * g.out_c + co];
                            }
                        }
                    }
                    pre[((n * g.out_h + oy) * g.out_w + ox) * g.out_c + co] = acc;
                }
            }
        }
    }
    let out = match act {
        Activation::Identity => pre.clone(),
        Activation::Relu => pre.iter().map(|v| v.max(0.0)).collect(),
    };
    (out, pre)
}

/// Direct gradients in f64 of `sum(r * out)`: `(dx, dw, db)`.
fn naive_backward(
    g: &ConvGeometry,
    act: Activation,
    x: &[f64],
    w: &[f64],
    b: &[f64],
    r: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (_, pre) = naive_forward(g, act, x, w, b);
    let dpre: Vec<f64> = match act {
        Activation::Identity => r.to_vec(),
        Activation::Relu => r.iter().zip(&pre).map(|(r, p)| if *p > 0.0 { *r } else { 0.0 }).collect(),
    };
    let (mut dx, mut dw, mut db) = (vec![0.0; x.len()], vec![0.0; w.len()], vec![0.0; b.len()]);
    for n in 0..g.batch {
        for oy in 0..g.out_h {
            for ox in 0..g.out_w {
                for co in 0..g.out_c {
                    let d = dpre[((n * g.out_h + oy) * g.out_w + ox) * g.out_c + co];
                    db[co] += d;
                    for ky in 0..g.kernel {
                        for kx in 0..g.kernel {
                            let iy = (oy * g.stride + ky) as isize - g.pad_top as isize;
                            let ix = (ox * g.stride + kx) as isize - g.pad_left as isize;
                            if iy < 0 || ix < 0 || iy >= g.in_h as isize || ix >= g.in_w as isize {
                                continue;
                            }
                            for ci in 0..g.in_c {
                                let xi = ((n * g.in_h + iy as usize) * g.in_w + ix as usize) * g.in_c + ci;
                                let wi = ((ky * g.kernel + kx) * g.in_c + ci) * g.out_c + co;
                                dw[wi] += d * x[xi];
                                dx[xi] += d * w[wi];
                            }
                        }
                    }
                }
            }
        }
    }
    (dx, dw, db)
}

/// The op through dfdx: output, and gradients of `sum(r * out)` for x, w, b.
struct OpResult {
    out: Vec<f32>,
    dx: Vec<f32>,
    dw: Vec<f32>,
    db: Vec<f32>,
}

fn run_op(c: &Case, x: &[f64], w: &[f64], b: &[f64], r: &[f64]) -> OpResult {
    let dev = Cpu::default();
    let f32s = |v: &[f64]| v.iter().map(|&a| a as f32).collect::<Vec<f32>>();
    let (h, wd, ci) = c.input;
    let k = c.spec.kernel;
    let xt = dev.tensor_from_vec(f32s(x), (c.batch, h, wd, ci));
    let wt = Param::new("w", vec![k, k, ci, c.filters], f32s(w)).unwrap();
    let bt = Param::new("b", vec![c.filters], f32s(b)).unwrap();
    let out = conv2d(xt.leaky_trace(), &wt, &bt, &c.spec).unwrap();
    let shape = *out.shape();
    let rt = dev.tensor_from_vec(f32s(r), shape);
    let out_values = out.retaped::<NoneTape>().as_vec();
    let grads = (out * rt).sum().backward();
    OpResult {
        out: out_values,
        dx: grads.get(&xt).as_vec(),
        dw: wt.grad_values().unwrap(),
        db: bt.grad_values().unwrap(),
    }
}

fn assert_close(what: &str, got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let err = (f64::from(*g) - w).abs();
        assert!(err <= tol * w.abs().max(1.0), "{what}[{i}]: got {g}, want {w} (error {err:e})");
    }
}

fn cases() -> Vec<Case> {
    use Activation::*;
    use Padding::*;
    vec![
        // The paper's layer type (even kernel, "same": 1 before, 2 after), batch 2.
        Case { batch: 2, input: (5, 6, 3), filters: 4, spec: spec(4, 1, Same, Relu) },
        Case { batch: 3, input: (6, 5, 2), filters: 3, spec: spec(3, 1, Same, Identity) },
        Case { batch: 2, input: (7, 6, 2), filters: 3, spec: spec(4, 2, Same, Identity) },
        Case { batch: 2, input: (7, 7, 3), filters: 2, spec: spec(3, 2, Valid, Relu) },
        Case { batch: 1, input: (6, 6, 1), filters: 2, spec: spec(2, 1, Valid, Identity) },
        // Strided with 8 and 16 filters: the direct kernels, on CPUs with AVX2 and FMA.
        Case { batch: 2, input: (6, 7, 3), filters: 8, spec: spec(4, 2, Same, Relu) },
        Case { batch: 1, input: (7, 6, 2), filters: 16, spec: spec(3, 2, Valid, Identity) },
    ]
}

#[test]
fn forward_matches_direct_convolution() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for c in cases() {
        let g = ConvGeometry::new(c.batch, c.input, c.filters, &c.spec).unwrap();
        let (x, w, b) = (
            random(c.batch * g.in_sample_len(), &mut rng),
            random(g.weight_len(), &mut rng),
            random(c.filters, &mut rng),
        );
        let r = random(c.batch * g.out_sample_len(), &mut rng);
        let (want, _) = naive_forward(&g, c.spec.activation, &x, &w, &b);
        let got = run_op(&c, &x, &w, &b, &r);
        assert_close(&format!("{:?} out", c.spec), &got.out, &want, 1e-5);
    }
}

#[test]
fn gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for c in cases() {
        let g = ConvGeometry::new(c.batch, c.input, c.filters, &c.spec).unwrap();
        let act = c.spec.activation;
        let (x, w, b) = (
            random(c.batch * g.in_sample_len(), &mut rng),
            random(g.weight_len(), &mut rng),
            random(c.filters, &mut rng),
        );
        let r = random(c.batch * g.out_sample_len(), &mut rng);
        let loss = |x: &[f64], w: &[f64], b: &[f64]| -> f64 {
            naive_forward(&g, act, x, w, b).0.iter().zip(&r).map(|(o, r)| o * r).sum()
        };
        let eps = 1e-6;
        let fd = |v: &[f64], f: &dyn Fn(&[f64]) -> f64| -> Vec<f64> {
            (0..v.len())
                .map(|i| {
                    let (mut up, mut down) = (v.to_vec(), v.to_vec());
                    up[i] += eps;
                    down[i] -= eps;
                    (f(&up) - f(&down)) / (2.0 * eps)
                })
                .collect()
        };
        let fd_x = fd(&x, &|v| loss(v, &w, &b));
        let fd_w = fd(&w, &|v| loss(&x, v, &b));
        let fd_b = fd(&b, &|v| loss(&x, &w, v));

        // The direct formulas agree with the finite differences (they are reused below).
        let (nx, nw, nb) = naive_backward(&g, act, &x, &w, &b, &r);
        for (name, a, f) in [("dx", &nx, &fd_x), ("dw", &nw, &fd_w), ("db", &nb, &fd_b)] {
            for (p, q) in a.iter().zip(f.iter()) {
                assert!((p - q).abs() < 1e-6 * q.abs().max(1.0), "naive {name}: {p} vs fd {q}");
            }
        }
        let got = run_op(&c, &x, &w, &b, &r);
        let what = format!("{:?}", c.spec);
        assert_close(&format!("{what} dx"), &got.dx, &fd_x, 1e-4);
        assert_close(&format!("{what} dw"), &got.dw, &fd_w, 1e-4);
        assert_close(&format!("{what} db"), &got.db, &fd_b, 1e-4);
    }
}

#[test]
fn multi_block_shapes_match_direct_formulas() {
    use Activation::*;
    use Padding::*;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // 40 columns x 128-wide patches: 12 rows per block, so 4 blocks with a partial last one.
    for c in [
        Case { batch: 2, input: (40, 40, 8), filters: 4, spec: spec(4, 1, Same, Relu) },
        Case { batch: 2, input: (41, 40, 8), filters: 5, spec: spec(4, 2, Same, Relu) },
        // 16 filters at stride 2: the direct kernels, on CPUs with AVX2 and FMA.
        Case { batch: 2, input: (41, 40, 8), filters: 16, spec: spec(3, 2, Same, Relu) },
    ] {
        let g = ConvGeometry::new(c.batch, c.input, c.filters, &c.spec).unwrap();
        assert!(g.out_blocks() > 1 || c.spec.stride > 1, "case must span several blocks");
        let (x, w, b) = (
            random(c.batch * g.in_sample_len(), &mut rng),
            random(g.weight_len(), &mut rng),
            random(c.filters, &mut rng),
        );
        let r = random(c.batch * g.out_sample_len(), &mut rng);
        let (want_out, _) = naive_forward(&g, c.spec.activation, &x, &w, &b);
        let (nx, nw, nb) = naive_backward(&g, c.spec.activation, &x, &w, &b, &r);
        let got = run_op(&c, &x, &w, &b, &r);
        assert_close("out", &got.out, &want_out, 1e-5);
        assert_close("dx", &got.dx, &nx, 1e-4);
        assert_close("dw", &got.dw, &nw, 1e-4);
        assert_close("db", &got.db, &nb, 1e-4);
    }
}

#[test]
fn gradients_accumulate_and_flow_upstream() {
    // x -> (x * 2) -> conv: the conv's input gradient must reach x through dfdx's own op,
    // and parameter gradients add to what is already in the gradient store.
    let dev = Cpu::default();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let c = Case { batch: 2, input: (5, 5, 2), filters: 3, spec: spec(3, 1, Padding::Same, Activation::Identity) };
    let g = ConvGeometry::new(c.batch, c.input, c.filters, &c.spec).unwrap();
    let (x, w, b) =
        (random(c.batch * g.in_sample_len(), &mut rng), random(g.weight_len(), &mut rng), random(c.filters, &mut rng));
    let direct = run_op(&c, &x, &w, &b, &vec![1.0; c.batch * g.out_sample_len()]);

    let f32s = |v: &[f64]| v.iter().map(|&a| a as f32).collect::<Vec<f32>>();
    let xt = dev.tensor_from_vec(f32s(&x), (2, 5, 5, 2));
    let wt = Param::new("w", vec![3, 3, 2, 3], f32s(&w)).unwrap();
    let bt = Param::new("b", vec![3], f32s(&b)).unwrap();
    let halved = xt.leaky_trace() * 0.5f32;
    let grads = conv2d(halved, &wt, &bt, &c.spec).unwrap().sum().backward();
    for (a, d) in grads.get(&xt).as_vec().iter().zip(&direct.dx) {
        assert!((a - 0.5 * d).abs() < 1e-5, "chain rule: {a} vs {}", 0.5 * d);
    }
    // The same parameters used twice on one tape: their gradients add up.
    bt.grad().clear();
    let first = conv2d(xt.leaky_trace(), &wt, &bt, &c.spec).unwrap().sum();
    let second = conv2d(xt.leaky_trace(), &wt, &bt, &c.spec).unwrap().sum();
    let _ = (first + second).backward();
    let pixels = (c.batch * 25) as f32;
    for v in bt.grad_values().unwrap() {
        assert!((v - 2.0 * pixels).abs() < 1e-3, "bias gradient {v} should be 2 x {pixels}");
    }
}

#[test]
fn no_input_gradient_when_not_asked() {
    let dev = Cpu::default();
    let mut s = spec(3, 1, Padding::Same, Activation::Relu);
    s.input_grad = false;
    let xt = dev.tensor_from_vec(vec![1.0f32; 2 * 4 * 4], (2, 4, 4, 1));
    let wt = Param::new("w", vec![3, 3, 1, 2], vec![0.5f32; 9 * 2]).unwrap();
    let bt = Param::new("b", vec![2], vec![0.0f32; 2]).unwrap();
    let grads = conv2d(xt.leaky_trace(), &wt, &bt, &s).unwrap().sum().backward();
    assert!(wt.grad_values().unwrap().iter().all(|v| *v > 0.0));
    // The input's gradient slot is never written: it stays absent (zeros if allocated).
    let mut grads = grads;
    assert!(grads.get_or_alloc_mut(&xt).unwrap().iter().all(|v| *v == 0.0));
}

#[test]
fn wrong_kernel_or_bias_shape_is_an_error() {
    let dev = Cpu::default();
    let s = spec(3, 1, Padding::Same, Activation::Relu);
    let xt = dev.tensor_from_vec(vec![0.0f32; 16], (1, 4, 4, 1));
    let wt = Param::new("w", vec![2, 2, 1, 2], vec![0.0f32; 8]).unwrap();
    let bt = Param::new("b", vec![2], vec![0.0f32; 2]).unwrap();
    assert!(matches!(conv2d(xt.clone(), &wt, &bt, &s), Err(crate::PolicyError::ConvShape(_))));
    let wt = Param::new("w", vec![3, 3, 1, 2], vec![0.0f32; 18]).unwrap();
    let bt = Param::new("b", vec![3], vec![0.0f32; 3]).unwrap();
    assert!(matches!(conv2d(xt, &wt, &bt, &s), Err(crate::PolicyError::ConvShape(_))));
}

#[test]
fn stride_one_paths_agree() {
    // The window kernels (used for stride 1) and the general im2col kernels on the same data.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let c = Case { batch: 2, input: (19, 23, 5), filters: 7, spec: spec(4, 1, Padding::Same, Activation::Relu) };
    let g = ConvGeometry::new(c.batch, c.input, c.filters, &c.spec).unwrap();
    let f32s = |v: Vec<f64>| v.into_iter().map(|a| a as f32).collect::<Vec<f32>>();
    let x = f32s(random(c.batch * g.in_sample_len(), &mut rng));
    let w = f32s(random(g.weight_len(), &mut rng));
    let b = f32s(random(c.filters, &mut rng));
    let dout = f32s(random(c.batch * g.out_sample_len(), &mut rng));
    let (mut out_a, mut out_b) = (vec![0.0; dout.len()], vec![0.0; dout.len()]);
    kernels::window::forward(&g, &x, &w, &b, true, &mut out_a, None);
    kernels::im2col::forward(&g, &x, &w, &b, true, &mut out_b, None);
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(p, q)| (p - q).abs() <= 1e-5 * q.abs().max(1.0));
    assert!(close(&out_a, &out_b));
    let mask: Vec<bool> = out_a.iter().map(|v| *v > 0.0).collect();
    let dpre = kernels::mask_gradient(&dout, &mask);
    let (dw_a, db_a) = kernels::window::backward_params(&g, &x, &dpre);
    let (dw_b, db_b) = kernels::im2col::backward_params(&g, &x, &dpre);
    assert!(close(&dw_a, &dw_b) && close(&db_a, &db_b));
    let (mut dx_a, mut dx_b) = (vec![1.0; x.len()], vec![1.0; x.len()]);
    kernels::window::backward_input(&g, &w, &dpre, &mut dx_a);
    kernels::im2col::backward_input(&g, &w, &dpre, &mut dx_b);
    assert!(close(&dx_a, &dx_b), "input gradients (added onto ones) differ");
}
