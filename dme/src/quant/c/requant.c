/* floor(v / 2^s) for either sign, the same on every compiler (C99 leaves the right shift of a
   negative value to the implementation) */
static inline int32_t floor_shift(int32_t v, uint8_t s) {
    return v >= 0 ? (v >> s) : ~(~v >> s);
}

static inline int16_t floor_shift16(int16_t v, uint8_t s) {
    return v >= 0 ? (v >> s) : ~(~v >> s);
}

/* acc * m, which fits int32 by construction (m has 16 bits and is chosen for the layer's largest
   accumulator). On AVR a 24-bit accumulator takes six byte products, only those that land in
   the low 32 bits, instead of libgcc's 32 x 32-bit multiplication: the top byte a2 is signed,
   its products are taken unsigned, so m0 * 2^24 comes off when it is negative. */
static DME_INLINE int32_t mul_acc(dme_acc acc, uint16_t m) {
#if defined(__AVR__) && DME_ACC24
    int32_t p;
    uint8_t zero;
    __asm__ (
        "mul %A[a], %A[m]\n\t"
        "mov %A[p], r0\n\t"
        "mov %B[p], r1\n\t"
        "clr %C[p]\n\t"
        "clr %D[p]\n\t"
        "clr %[z]\n\t"
        "mul %A[a], %B[m]\n\t"
        "add %B[p], r0\n\t"
        "adc %C[p], r1\n\t"
        "adc %D[p], %[z]\n\t"
        "mul %B[a], %A[m]\n\t"
        "add %B[p], r0\n\t"
        "adc %C[p], r1\n\t"
        "adc %D[p], %[z]\n\t"
        "mul %B[a], %B[m]\n\t"
        "add %C[p], r0\n\t"
        "adc %D[p], r1\n\t"
        "mul %C[a], %A[m]\n\t"
        "add %C[p], r0\n\t"
        "adc %D[p], r1\n\t"
        "mul %C[a], %B[m]\n\t"
        "add %D[p], r0\n\t"
        "sbrc %C[a], 7\n\t"
        "sub %D[p], %A[m]\n\t"
        "clr r1\n\t"
        : [p] "=&r" (p), [z] "=&r" (zero)
        : [a] "r" (acc), [m] "r" (m)
        : "r0");
    return p;
#else
    return (int32_t)acc * (int32_t)m;
#endif
}

/* sat8(floor((acc * m + 2^(k-1)) / 2^k)), computed as floor((floor(acc * m / 2^(k-1)) + 1) / 2)
   (the same number, without a variable 2^(k-1)). For k > 17 (the usual case) the last shifts
   run in 16 bits: after the first 16 the value fits. */
static DME_INLINE int8_t requant(dme_acc acc, uint16_t m, uint8_t k) {
    int32_t v = mul_acc(acc, m);
    if (k > 17) {
        int16_t h = floor_shift16((int16_t)floor_shift(v, 16), k - 17);
        h = floor_shift16(h + 1, 1);
        return h > 127 ? 127 : (h < -127 ? -127 : (int8_t)h);
    }
    if (k > 0) v = floor_shift(floor_shift(v, k - 1) + 1, 1);
    return v > 127 ? 127 : (v < -127 ? -127 : (int8_t)v);
}

