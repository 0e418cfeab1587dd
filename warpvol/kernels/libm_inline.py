"""``expf`` inline, bit for bit the C library's, for the adjoint's hot loop.

A CPU kernel's ``wp.exp`` of a float is a call of the C library's ``expf``; every SSE/AVX register
is caller-saved, so a call in a loop forces the loop's live values to the stack and back.
:func:`expf_inline` is glibc's own ``expf`` (Szabolcs Nagy's algorithm, in glibc since 2.27 and in
musl: ``exp(x) = 2^(k/32) 2^(r/32)``, ``k`` the rounding of ``x 32/ln 2``, a 32-entry table of
``2^(i/32)`` and a cubic in ``r``), in double precision, with the table and constants as this
machine's ``libm.so.6`` (glibc 2.36) holds them and the fused multiply-adds of its FMA variant
(``__expf_fma``: the rounding to ``k`` and ``r = x 32/ln 2 - k`` fused, as GCC compiles glibc's
source with ``-mfma``; without that fusion one float of the range below differs). Checked against
the C library for every float32 of ``[-103, -0.0099]`` (111,922,277 values, the range
:func:`opacity_inline` uses) and 8 million random floats: equal bit for bit. Outside ``(-103, 88)``
(and for NaN) it calls the C library's.

:func:`opacity_inline` is ``classification.opacity`` with it (the same branches, so the same bits);
the forward kernels keep the library call. The same treatment of ``logf`` (glibc's 16-entry
``(1/c, log c)`` table, bit for bit on every float of ``[1e-30, 1]``) in ``extinction`` made the
solid adjoint kernel 1.38 x slower (single-thread backward, every gradient): not used.

Options
-------
None.
"""

import warp as wp

_EXPF = """
if (!(x > -103.0f && x < 88.0f)) return wp::exp(x);
static const unsigned long long T[32] = {
  0x3ff0000000000000ull, 0x3fefd9b0d3158574ull, 0x3fefb5586cf9890full, 0x3fef9301d0125b51ull,
  0x3fef72b83c7d517bull, 0x3fef54873168b9aaull, 0x3fef387a6e756238ull, 0x3fef1e9df51fdee1ull,
  0x3fef06fe0a31b715ull, 0x3feef1a7373aa9cbull, 0x3feedea64c123422ull, 0x3feece086061892dull,
  0x3feebfdad5362a27ull, 0x3feeb42b569d4f82ull, 0x3feeab07dd485429ull, 0x3feea47eb03a5585ull,
  0x3feea09e667f3bcdull, 0x3fee9f75e8ec5f74ull, 0x3feea11473eb0187ull, 0x3feea589994cce13ull,
  0x3feeace5422aa0dbull, 0x3feeb737b0cdc5e5ull, 0x3feec49182a3f090ull, 0x3feed503b23e255dull,
  0x3feee89f995ad3adull, 0x3feeff76f2fb5e47ull, 0x3fef199bdd85529cull, 0x3fef3720dcef9069ull,
  0x3fef5818dcfba487ull, 0x3fef7c97337b9b5full, 0x3fefa4afa2a490daull, 0x3fefd0765b6e4540ull};
const double inv_ln2_n = 46.16624130844683, shift = 6755399441055744.0;
const double c0 = 1.6938359250920212e-06, c1 = 0.00023459809789509004, c2 = 0.021660849396613134;
double xd = (double)x;
double kd = __builtin_fma(inv_ln2_n, xd, shift);
unsigned long long ki;
__builtin_memcpy(&ki, &kd, 8);
kd -= shift;
double r = __builtin_fma(inv_ln2_n, xd, -kd);
unsigned long long t = T[ki % 32] + (ki << 47);
double s;
__builtin_memcpy(&s, &t, 8);
double z = __builtin_fma(c0, r, c1);
double r2 = r * r;
double y = __builtin_fma(c2, r, 1.0);
y = __builtin_fma(z, r2, y);
return (float)(y * s);
"""

@wp.func_native(_EXPF)
def expf_inline(x: float) -> float:
    """``wp.exp(x)`` bit for bit (glibc's ``expf``), inline: no call on ``(-103, 88)``.

    Parameters
    ----------
    x : float
        The argument.
    """
    ...


@wp.func
def opacity_inline(tau: float) -> float:
    """``classification.opacity`` with :func:`expf_inline` (the same branches and bits).

    Parameters
    ----------
    tau : float
        The optical depth, ``>= 0``.
    """
    if tau < 0.01:
        return tau * (1.0 - tau * (0.5 - tau * (1.0 / 6.0 - tau * (1.0 / 24.0))))
    return 1.0 - expf_inline(-tau)
