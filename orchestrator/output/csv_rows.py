"""CSV text of whole float64 blocks, every value written exactly as Python's ``repr(float)``.

``results.csv`` has always held ``",".join(repr(v) for v in row)`` per row: the shortest text
that reads back to the same double (``0.30000000000000004``, ``1e-05``, ``1e+16``, ``-0.0``,
``nan``, ``inf``). Python's repr costs about 1 us a value (David Gay's dtoa), many times a
simulation step, so :func:`csv_rows` formats a whole block in C: the shortest digits by Ulf
Adams' Ryu algorithm (PLDI 2018; its tables computed here with exact integers), laid out by
CPython's rule for ``repr`` (``format_float_short`` of Python/pystrtod.c, code ``'r'``):
positional notation for a decimal point position ``decpt`` in (-4, 16], with ``.0`` added to a
whole number, else ``d.ddde+XX`` with at least two exponent digits. Ryu's digits are those of
Gay's shortest mode (shortest, then nearest, ties to even), so the text is repr's bit for bit.

The library is compiled once per source version (:mod:`orchestrator.stepping.native`); without
a C compiler :func:`csv_rows` falls back to ``repr`` in Python (same text, slower).
"""
from __future__ import annotations

import ctypes

import numpy as np

#: most characters of one value and its separator: "-2.2250738585072014e-308,"
VALUE_WIDTH = 25
#: bits of the table entries (Ryu's DOUBLE_POW5_INV_BITCOUNT / DOUBLE_POW5_BITCOUNT)
_BITS = 125
#: entries of the tables 5^-q (e2 >= 0) and 5^i (e2 < 0) that binary64 needs
_INV_ENTRIES, _ENTRIES = 342, 326


def _table(name: str, entries: list[int]) -> str:
    rows = ",\n".join(f"  {{{v & (2 ** 64 - 1)}u, {v >> 64}u}}" for v in entries)
    return f"static const uint64_t {name}[{len(entries)}][2] = {{\n{rows}\n}};\n"


def _tables() -> str:
    """Ryu's tables: 5^i (its top 125 bits) and 2^(bits(5^q) - 1 + 125) / 5^q rounded up,
    each as {low 64 bits, high 64 bits}."""
    pow5 = [5 ** i >> (5 ** i).bit_length() - _BITS if (5 ** i).bit_length() > _BITS
            else 5 ** i << _BITS - (5 ** i).bit_length() for i in range(_ENTRIES)]
    inverse = [2 ** ((5 ** q).bit_length() - 1 + _BITS) // 5 ** q + 1
               for q in range(_INV_ENTRIES)]
    return _table("POW5_INV_SPLIT", inverse) + _table("POW5_SPLIT", pow5)


_INCLUDES = "#include <stdint.h>\n#include <string.h>\n"

_SOURCE = r"""
typedef unsigned __int128 u128;
#define BITS %(bits)d
static const char PAIRS[201] = "%(pairs)s";

static inline uint32_t pow5bits(int32_t e) { return (((uint32_t)e * 1217359u) >> 19) + 1; }
static inline uint32_t log10_pow2(int32_t e) { return ((uint32_t)e * 78913u) >> 18; }
static inline uint32_t log10_pow5(int32_t e) { return ((uint32_t)e * 732923u) >> 20; }

static inline uint32_t pow5_factor(uint64_t v) {
    uint32_t count = 0;
    while (v %% 5 == 0) { v /= 5; ++count; }
    return count;
}

static inline uint64_t mul_shift(uint64_t m, const uint64_t* mul, int32_t j) {
    u128 low = (u128)m * mul[0], high = (u128)m * mul[1];
    return (uint64_t)(((low >> 64) + high) >> (j - 64));
}

/* Ryu's d2d: the shortest decimal digits *digits x 10^*exp10 that read back to the double of
   mantissa field m and exponent field e (finite, not zero) */
static void shortest(uint64_t m, uint32_t e, uint64_t* digits, int32_t* exp10) {
    int32_t e2;
    uint64_t m2;
    if (e == 0) { e2 = 1 - 1023 - 52 - 2; m2 = m; }
    else { e2 = (int32_t)e - 1023 - 52 - 2; m2 = (1ull << 52) | m; }
    const int even = (m2 & 1) == 0;
    const uint64_t mv = 4 * m2;
    const uint32_t mm_shift = m != 0 || e <= 1;
    uint64_t vr, vp, vm;
    int32_t e10;
    int vm_zeros = 0, vr_zeros = 0;
    if (e2 >= 0) {
        const uint32_t q = log10_pow2(e2) - (e2 > 3);
        const int32_t k = BITS + pow5bits((int32_t)q) - 1;
        const int32_t i = -e2 + (int32_t)q + k;
        e10 = (int32_t)q;
        vr = mul_shift(mv, POW5_INV_SPLIT[q], i);
        vp = mul_shift(mv + 2, POW5_INV_SPLIT[q], i);
        vm = mul_shift(mv - 1 - mm_shift, POW5_INV_SPLIT[q], i);
        if (q <= 21) {
            if (mv %% 5 == 0) vr_zeros = pow5_factor(mv) >= q;
            else if (even) vm_zeros = pow5_factor(mv - 1 - mm_shift) >= q;
            else vp -= pow5_factor(mv + 2) >= q;
        }
    } else {
        const uint32_t q = log10_pow5(-e2) - (-e2 > 1);
        const int32_t i = -e2 - (int32_t)q;
        const int32_t k = (int32_t)pow5bits(i) - BITS;
        const int32_t j = (int32_t)q - k;
        e10 = (int32_t)q + e2;
        vr = mul_shift(mv, POW5_SPLIT[i], j);
        vp = mul_shift(mv + 2, POW5_SPLIT[i], j);
        vm = mul_shift(mv - 1 - mm_shift, POW5_SPLIT[i], j);
        if (q <= 1) {
            vr_zeros = 1;
            if (even) vm_zeros = mm_shift == 1;
            else --vp;
        } else if (q < 63) {
            vr_zeros = (mv & ((1ull << q) - 1)) == 0;
        }
    }
    int32_t removed = 0;
    uint32_t last = 0;
    uint64_t out;
    if (vm_zeros || vr_zeros) {
        while (vp / 10 > vm / 10) {
            vm_zeros &= vm %% 10 == 0;
            vr_zeros &= last == 0;
            last = (uint32_t)(vr %% 10);
            vr /= 10; vp /= 10; vm /= 10;
            ++removed;
        }
        if (vm_zeros) {
            while (vm %% 10 == 0) {
                vr_zeros &= last == 0;
                last = (uint32_t)(vr %% 10);
                vr /= 10; vp /= 10; vm /= 10;
                ++removed;
            }
        }
        if (vr_zeros && last == 5 && vr %% 2 == 0) last = 4;  /* exactly half: to even */
        out = vr + ((vr == vm && (!even || !vm_zeros)) || last >= 5);
    } else {
        int round_up = 0;
        if (vp / 100 > vm / 100) {
            round_up = vr %% 100 >= 50;
            vr /= 100; vp /= 100; vm /= 100;
            removed += 2;
        }
        while (vp / 10 > vm / 10) {
            round_up = vr %% 10 >= 5;
            vr /= 10; vp /= 10; vm /= 10;
            ++removed;
        }
        out = vr + (vr == vm || round_up);
    }
    *digits = out;
    *exp10 = e10 + removed;
}

/* one value as repr(float) at p; returns the end */
static char* repr(double v, char* p) {
    uint64_t bits;
    memcpy(&bits, &v, 8);
    const int negative = (int)(bits >> 63);
    const uint64_t m = bits & ((1ull << 52) - 1);
    const uint32_t e = (uint32_t)((bits >> 52) & 0x7ff);
    if (e == 0x7ff) {
        if (m) { memcpy(p, "nan", 3); return p + 3; }
        if (negative) *p++ = '-';
        memcpy(p, "inf", 3);
        return p + 3;
    }
    if (negative) *p++ = '-';
    if (e == 0 && m == 0) { memcpy(p, "0.0", 3); return p + 3; }
    uint64_t digits;
    int32_t exp10;
    shortest(m, e, &digits, &exp10);
    char text[20];
    char* s = text + 20;
    uint64_t d = digits;
    for (; d >= 100; d /= 100) { s -= 2; memcpy(s, PAIRS + 2 * (d %% 100), 2); }
    if (d >= 10) { s -= 2; memcpy(s, PAIRS + 2 * d, 2); }
    else *--s = (char)('0' + d);
    const int n = (int)(text + 20 - s);
    const int decpt = n + exp10;  /* value = 0.s x 10^decpt */
    if (decpt > -4 && decpt <= 16) {
        if (decpt <= 0) {
            *p++ = '0'; *p++ = '.';
            for (int z = 0; z < -decpt; ++z) *p++ = '0';
            memcpy(p, s, n); p += n;
        } else if (decpt < n) {
            memcpy(p, s, decpt); p += decpt;
            *p++ = '.';
            memcpy(p, s + decpt, n - decpt); p += n - decpt;
        } else {
            memcpy(p, s, n); p += n;
            for (int z = n; z < decpt; ++z) *p++ = '0';
            *p++ = '.'; *p++ = '0';
        }
        return p;
    }
    *p++ = s[0];
    if (n > 1) { *p++ = '.'; memcpy(p, s + 1, n - 1); p += n - 1; }
    int x = decpt - 1;
    *p++ = 'e';
    *p++ = x < 0 ? '-' : '+';
    if (x < 0) x = -x;
    if (x >= 100) { *p++ = (char)('0' + x / 100); x %%= 100; }
    *p++ = (char)('0' + x / 10);
    *p++ = (char)('0' + x %% 10);
    return p;
}

/* rows x cols doubles (row-major) as CSV lines "v,v,...\n" into out (at least
   rows * cols * VALUE_WIDTH bytes); returns the bytes written */
int64_t csv_rows(const double* data, int64_t rows, int64_t cols, char* out) {
    char* p = out;
    for (int64_t r = 0; r < rows; ++r) {
        for (int64_t c = 0; c < cols; ++c) {
            p = repr(data[r * cols + c], p);
            *p++ = c + 1 < cols ? ',' : '\n';
        }
    }
    return (int64_t)(p - out);
}
"""

_LIBRARY: ctypes.CDLL | None | bool = None


def source() -> str:
    """The C source of the formatter (tables included)."""
    pairs = "".join(f"{k:02d}" for k in range(100))
    return _INCLUDES + _tables() + _SOURCE % {"bits": _BITS, "pairs": pairs}


def _library() -> ctypes.CDLL | None:
    """The compiled formatter, or None when it cannot be compiled here (no C compiler)."""
    global _LIBRARY
    if _LIBRARY is None:
        from fmus.compile import CompileError
        from models.errors import InputError
        from orchestrator.stepping.native import shared_library
        try:
            lib = ctypes.CDLL(str(shared_library("smcosim_csv_rows", source())))
        except (CompileError, InputError, OSError):
            _LIBRARY = False
        else:
            lib.csv_rows.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64,
                                     ctypes.c_void_p]
            lib.csv_rows.restype = ctypes.c_int64
            _LIBRARY = lib
    return _LIBRARY or None


def csv_rows(block: np.ndarray) -> bytes | memoryview:
    """The CSV lines of a 2-D block (one line per row, ``repr`` of each value, comma
    separated, ``\\n`` ended) as ASCII bytes."""
    block = np.ascontiguousarray(block, dtype=np.float64)
    if block.ndim != 2:
        raise ValueError(f"csv_rows takes a 2-D block, got shape {block.shape}")
    lib = _library()
    if lib is None:
        return "".join(",".join(map(repr, row)) + "\n" for row in block.tolist()).encode()
    out = np.empty(block.size * VALUE_WIDTH, dtype=np.uint8)
    size = lib.csv_rows(block.ctypes.data, block.shape[0], block.shape[1], out.ctypes.data)
    return memoryview(out)[:size]
