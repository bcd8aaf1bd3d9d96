"""A zlib stream of run-length tokens (zlib's ``Z_RLE`` strategy) for the PNG masks, in runs.

zlib's deflate and adler32 cost about a nanosecond a byte even over the zeros that most of
a mask is. Here the bytes are taken as runs of one value (compared 32 bytes at a time), each run
giving its tokens (a literal, then matches of distance 1 of up to 258 bytes) and its adler32
update in closed form, so a run costs about the same whatever its length. The tokens are
zlib's ``Z_RLE`` tokens; they go out in one dynamic-Huffman block (RFC 1950, 1951).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_MOD = 65521  # adler32's modulus
# RFC 1951 3.2.5: the first length of each length symbol 257..285, and its extra bits
_LEN_BASE = np.array([3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99,
                      115, 131, 163, 195, 227, 258], np.int64)
_LEN_XBITS = np.array([0] * 8 + [1] * 4 + [2] * 4 + [3] * 4 + [4] * 4 + [5] * 4 + [0], np.int64)
_LEN_SYM = np.zeros(259, np.int64)  # a match's length -> its symbol's index (symbol - 257)
for _k, _b in enumerate(_LEN_BASE):
    _LEN_SYM[_b:] = _k
# RFC 1951 3.2.7: the order the code-length code's lengths are sent in
_CL_ORDER = np.array([16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15], np.int64)


def zlib_rle(raw):
    """A zlib stream of ``raw`` (1-D contiguous uint8) that zlib inflates back to it.

    Parameters
    ----------
    raw : (n,) uint8, C-contiguous

    Returns
    -------
    bytes
        2-byte header, one final dynamic-Huffman block, adler32.
    """
    ends, adler = _runs(raw)
    freq = _frequencies(raw, ends)
    lengths = huffman_lengths(freq, 15)
    hv, hn = _block_header(lengths)
    out = _emit(raw, ends, lengths, canonical_codes(lengths), hv, hn, freq)
    return b"\x78\x01" + out.tobytes() + int(adler).to_bytes(4, "big")


@njit(cache=True, nogil=True)
def _runs(raw):
    """(the end of each run of one value in ``raw``, adler32 of ``raw``): a run costs the
    same whatever its length, the bytes it spans compared 32 at a time where aligned, and
    adler32's sums (a: 1 + the bytes; b: the sum of a after each byte) advanced in closed
    form."""
    n = len(raw)
    words = raw[:n - n % 8].view(np.uint64)
    ends = np.empty(1024, np.int64)
    k, a, b, i = 0, 1, 0, 0
    while i < n:
        v = raw[i]
        j = _run_end(raw, words, i + 1, v)
        run = j - i
        b = (b + (run % _MOD) * a + v * ((run * (run + 1) // 2) % _MOD)) % _MOD  # a before the run
        a = (a + (run % _MOD) * v) % _MOD
        if k == len(ends):
            ends = np.concatenate((ends, np.empty(k, np.int64)))
        ends[k] = j
        k += 1
        i = j
    return ends[:k], (b << 16) | a


@njit(cache=True, nogil=True, inline="always")
def _run_end(raw, words, j, v):
    """The first index from j on whose byte is not v."""
    n = len(raw)
    while j < n and j & 7 and raw[j] == v:
        j += 1
    if j & 7 == 0:
        p = np.uint64(v) * np.uint64(0x0101010101010101)
        w = j >> 3
        # four words a step: the or of their differences is one test, which LLVM vectorises
        while w + 4 <= len(words) and ((words[w] ^ p) | (words[w + 1] ^ p) | (words[w + 2] ^ p) | (words[w + 3] ^ p)) == 0:
            w += 4
        while w < len(words) and words[w] == p:
            w += 1
        j = w << 3
    while j < n and raw[j] == v:
        j += 1
    return j


@njit(cache=True, nogil=True, inline="always")
def _tokens(run):
    """A run's tokens, zlib's Z_RLE ones: (literals, matches of 258, the last match's length
    or 0). After its first byte a run is matches at distance 1, literals where under 3 left."""
    m = run - 1
    r = m % 258
    return (1 + r, m // 258, 0) if r < 3 else (1, m // 258, r)


@njit(cache=True, nogil=True)
def _frequencies(raw, ends):
    """Each literal/length symbol's count in the runs' tokens, the end of block's 1."""
    freq = np.zeros(286, np.int64)
    i = 0
    for j in ends:
        lit, full, last = _tokens(j - i)
        freq[raw[i]] += lit
        freq[285] += full
        if last:
            freq[257 + _LEN_SYM[last]] += 1
        i = j
    freq[256] = 1
    return freq


@njit(cache=True, nogil=True)
def huffman_lengths(freq, limit):
    """Code lengths of a complete prefix code for the symbols of non-zero frequency, none
    longer than ``limit`` (the frequencies halved until none is: rare, and close enough).

    Parameters
    ----------
    freq : (k,) int64
    limit : int

    Returns
    -------
    (k,) int64
        0 for the unused symbols. At least two symbols get a code (zlib's inflate wants a
        complete code, which one symbol cannot make).
    """
    f = freq.copy()
    for s in range(2):
        if np.count_nonzero(f) < 2 and f[s] == 0:
            f[s] = 1
    used = np.flatnonzero(f)
    m = len(used)
    while True:
        # Huffman's merges by two queues: the leaves by weight, and the merged nodes, which
        # come out in order of weight, so the lightest two are at the queues' heads
        leaf = used[np.argsort(f[used], kind="mergesort")]
        weight = np.zeros(2 * m - 1, np.int64)  # leaves 0..m-1 (sorted), merged nodes after
        weight[:m] = f[leaf]
        parent = np.zeros(2 * m - 1, np.int64)
        lo, mid = 0, m  # the heads of the two queues
        for node in range(m, 2 * m - 1):
            for _ in range(2):
                pick = mid if mid < node and (lo >= m or weight[mid] < weight[lo]) else lo
                parent[pick] = node
                weight[node] += weight[pick]
                mid, lo = (mid + 1, lo) if pick == mid else (mid, lo + 1)
        depth = np.zeros(2 * m - 1, np.int64)
        for node in range(2 * m - 3, -1, -1):  # a parent comes after its children
            depth[node] = depth[parent[node]] + 1
        if depth[:m].max() <= limit:
            lengths = np.zeros(len(f), np.int64)
            lengths[leaf] = depth[:m]
            return lengths
        f[used] = np.maximum(f[used] // 2, 1)


@njit(cache=True, nogil=True)
def canonical_codes(lengths):
    """RFC 1951 3.2.2's codes for the lengths, bit-reversed (deflate sends a Huffman code's
    first bit first, into the low bits of each byte)."""
    count = np.zeros(17, np.int64)
    for n in lengths:
        count[n] += 1
    count[0] = 0
    nxt = np.zeros(17, np.int64)
    for n in range(1, 17):
        nxt[n] = (nxt[n - 1] + count[n - 1]) << 1
    codes = np.zeros(len(lengths), np.int64)
    for s in range(len(lengths)):
        n = lengths[s]
        if n:
            c, r = nxt[n], 0
            nxt[n] += 1
            for _ in range(n):
                r, c = (r << 1) | (c & 1), c >> 1
            codes[s] = r
    return codes


@njit(cache=True, nogil=True)
def _block_header(lengths):
    """(values, bit counts) of a final dynamic block's header: the 286 literal/length code
    lengths and two distance codes of 1 bit (only distance 1 is used; two make the code
    complete), run-length coded by RFC 1951 3.2.7 (zeros by 17 and 18; 16 is not used)."""
    seq = np.concatenate((lengths, np.ones(2, np.int64)))
    sym = np.zeros(len(seq), np.int64)
    extra = np.zeros(len(seq), np.int64)  # 17's and 18's repeat counts
    k, i = 0, 0
    while i < len(seq):
        run = 1
        while seq[i] == 0 and i + run < len(seq) and seq[i + run] == 0 and run < 138:
            run += 1
        if seq[i] == 0 and run >= 11:
            sym[k], extra[k] = 18, run - 11
        elif seq[i] == 0 and run >= 3:
            sym[k], extra[k] = 17, run - 3
        else:
            run = 1
            sym[k] = seq[i]
        i += run
        k += 1
    cl = huffman_lengths(np.bincount(sym[:k], minlength=19), 7)
    clc = canonical_codes(cl)
    ncl = 4
    for q in range(19):
        if cl[_CL_ORDER[q]]:
            ncl = max(ncl, q + 1)
    vals = np.zeros(5 + 19 + 2 * k, np.int64)
    bits = np.zeros(5 + 19 + 2 * k, np.int64)
    vals[:5] = np.array([1, 2, 286 - 257, 2 - 1, ncl - 4])  # BFINAL, BTYPE dynamic, HLIT, HDIST, HCLEN
    bits[:5] = np.array([1, 2, 5, 5, 4])
    for q in range(ncl):
        vals[5 + q], bits[5 + q] = cl[_CL_ORDER[q]], 3
    at = 5 + ncl
    for q in range(k):
        s = sym[q]
        vals[at], bits[at] = clc[s], cl[s]
        vals[at + 1], bits[at + 1] = extra[q], 7 if s == 18 else (3 if s == 17 else 0)
        at += 2
    return vals[:at], bits[:at]


@njit(cache=True, nogil=True)
def _emit(raw, ends, lengths, codes, hv, hn, freq):
    """The block: header, the runs' tokens (a run's literals before its matches: all its
    bytes are one value, so a match after the first literal copies it all the same), the
    end of block; in bytes, the last one padded with zeros."""
    bits = hn.sum() + (freq * lengths).sum() + (freq[257:] * (_LEN_XBITS + 1)).sum()  # + 1: distance
    out = np.empty(bits // 8 + 16, np.uint8)
    acc, nb, pos = np.uint64(0), 0, 0
    for k in range(len(hv)):
        acc, nb, pos = _put(out, acc, nb, pos, hv[k], hn[k])
    i = 0
    for j in ends:
        v = raw[i]
        lit, full, last = _tokens(j - i)
        for _ in range(lit):
            acc, nb, pos = _put(out, acc, nb, pos, codes[v], lengths[v])
        for _ in range(full):
            acc, nb, pos = _match(out, acc, nb, pos, 258, codes, lengths)
        if last:
            acc, nb, pos = _match(out, acc, nb, pos, last, codes, lengths)
        i = j
    acc, nb, pos = _put(out, acc, nb, pos, codes[256], lengths[256] + 7)  # + 7 zeros: the padding
    return out[:pos]


@njit(cache=True, nogil=True, inline="always")
def _match(out, acc, nb, pos, length, codes, lengths):
    """A match of ``length`` at distance 1: its length symbol, extra bits, distance code 0."""
    k = _LEN_SYM[length]
    acc, nb, pos = _put(out, acc, nb, pos, codes[257 + k], lengths[257 + k])
    acc, nb, pos = _put(out, acc, nb, pos, length - _LEN_BASE[k], _LEN_XBITS[k])
    return _put(out, acc, nb, pos, 0, 1)


@njit(cache=True, nogil=True, inline="always")
def _put(out, acc, nb, pos, value, bits):
    """``bits`` low bits of ``value`` after the ``nb`` pending in ``acc``; whole bytes out."""
    acc |= np.uint64(value) << np.uint64(nb)
    nb += bits
    while nb >= 8:
        out[pos] = acc & np.uint64(255)
        acc >>= np.uint64(8)
        nb -= 8
        pos += 1
    return acc, nb, pos
