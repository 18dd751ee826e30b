// Shared body of the f32x8 / f64x4 kernel helpers, included by float.rs
// with `V` (the vector), `S` (the scalar) and `L` (lanes) in scope.

#[inline(always)]
pub(super) fn load(s: &[S]) -> V {
    let a: [S; L] = s.try_into().expect("chunk of exactly L lanes");
    V::from(a)
}

/// `dst[i] = f(x[i])`, SIMD body and scalar tail.
#[inline(always)]
pub(super) fn map2(dst: &mut [S], x: &[S], fv: impl Fn(V) -> V, fs: impl Fn(S) -> S) {
    let n = dst.len();
    assert_eq!(n, x.len(), "element kernel: length mismatch");
    let m = n - n % L;
    for (d, s) in dst[..m].chunks_exact_mut(L).zip(x[..m].chunks_exact(L)) {
        d.copy_from_slice(&fv(load(s)).to_array());
    }
    for (d, s) in dst[m..].iter_mut().zip(&x[m..]) {
        *d = fs(*s);
    }
}

/// `x[i] = f(x[i])`.
#[inline(always)]
pub(super) fn map_inplace(x: &mut [S], fv: impl Fn(V) -> V, fs: impl Fn(S) -> S) {
    let n = x.len();
    let m = n - n % L;
    for d in x[..m].chunks_exact_mut(L) {
        let r = fv(load(d));
        d.copy_from_slice(&r.to_array());
    }
    for d in x[m..].iter_mut() {
        *d = fs(*d);
    }
}

/// `dst[i] = f(a[i], b[i])`.
#[inline(always)]
pub(super) fn zip3(
    dst: &mut [S],
    a: &[S],
    b: &[S],
    fv: impl Fn(V, V) -> V,
    fs: impl Fn(S, S) -> S,
) {
    let n = dst.len();
    assert!(n == a.len() && n == b.len(), "element kernel: length mismatch");
    let m = n - n % L;
    for ((d, x), y) in dst[..m]
        .chunks_exact_mut(L)
        .zip(a[..m].chunks_exact(L))
        .zip(b[..m].chunks_exact(L))
    {
        d.copy_from_slice(&fv(load(x), load(y)).to_array());
    }
    for ((d, x), y) in dst[m..].iter_mut().zip(&a[m..]).zip(&b[m..]) {
        *d = fs(*x, *y);
    }
}

/// Mish on a vector (see the module docs for the formula).
#[inline(always)]
pub(super) fn mish_simd(x: V) -> V {
    let two = V::splat(2.0);
    let e = exp_mish(x.max(V::splat(-30.0)).min(V::splat(20.0)));
    let n = e * (e + two);
    x * (n / (n + two))
}

/// Mish' on a vector.
#[inline(always)]
pub(super) fn mish_grad_simd(x: V) -> V {
    mish_and_grad_simd(x).1
}

/// Mish and Mish' on a vector, sharing the exponential.
#[inline(always)]
pub(super) fn mish_and_grad_simd(x: V) -> (V, V) {
    let one = V::splat(1.0);
    let two = V::splat(2.0);
    let e = exp_mish(x.max(V::splat(-30.0)).min(V::splat(20.0)));
    let n = e * (e + two);
    let w = n / (n + two);
    let sig = e / (one + e);
    (x * w, w + x * (one - w * w) * sig)
}
