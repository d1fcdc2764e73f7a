/* requant with the shift folded into the multiplier, m = M * 2^(24-k) < 2^24 for k in 16..24:
   sat8(floor((acc * m + 2^23) / 2^24)) is requant's number (numerator and denominator times
   2^(24-k)), and the shift by 24 is a choice of bytes. On AVR the 48-bit product of the 24-bit
   accumulator and m takes nine byte products: the lowest byte never carries, the signed top byte
   of acc is multiplied unsigned and m comes off bytes 3-5 when it is negative, and the rounding
   2^23 is bit 7 of byte 2 carried into byte 3. */
static DME_INLINE int8_t requant24(dme_acc acc, uint32_t m) {
#if defined(__AVR__)
    __int24 h;
    uint8_t p1, p2, z;
    __asm__ (
        "clr %[z]\n\t"
        "mul %A[a], %A[m]\n\t"
        "mov %[p1], r1\n\t"
        "clr %[p2]\n\t"
        "clr %A[h]\n\t"
        "clr %B[h]\n\t"
        "clr %C[h]\n\t"
        "mul %A[a], %B[m]\n\t"
        "add %[p1], r0\n\t"
        "adc %[p2], r1\n\t"
        "mul %B[a], %A[m]\n\t"
        "add %[p1], r0\n\t"
        "adc %[p2], r1\n\t"
        "adc %A[h], %[z]\n\t"
        "mul %A[a], %C[m]\n\t"
        "add %[p2], r0\n\t"
        "adc %A[h], r1\n\t"
        "adc %B[h], %[z]\n\t"
        "mul %B[a], %B[m]\n\t"
        "add %[p2], r0\n\t"
        "adc %A[h], r1\n\t"
        "adc %B[h], %[z]\n\t"
        "mul %C[a], %A[m]\n\t"
        "add %[p2], r0\n\t"
        "adc %A[h], r1\n\t"
        "adc %B[h], %[z]\n\t"
        "mul %B[a], %C[m]\n\t"
        "add %A[h], r0\n\t"
        "adc %B[h], r1\n\t"
        "adc %C[h], %[z]\n\t"
        "mul %C[a], %B[m]\n\t"
        "add %A[h], r0\n\t"
        "adc %B[h], r1\n\t"
        "adc %C[h], %[z]\n\t"
        "mul %C[a], %C[m]\n\t"
        "add %B[h], r0\n\t"
        "adc %C[h], r1\n\t"
        "sbrs %C[a], 7\n\t"
        "rjmp 1f\n\t"
        "sub %A[h], %A[m]\n\t"
        "sbc %B[h], %B[m]\n\t"
        "sbc %C[h], %C[m]\n\t"
        "1:\n\t"
        "lsl %[p2]\n\t"
        "adc %A[h], %[z]\n\t"
        "adc %B[h], %[z]\n\t"
        "adc %C[h], %[z]\n\t"
        "clr r1\n\t"
        : [h] "=&r" (h), [p1] "=&r" (p1), [p2] "=&r" (p2), [z] "=&r" (z)
        : [a] "r" (acc), [m] "r" (m)
        : "r0");
#else
    int64_t v = (int64_t)acc * (int64_t)m + ((int64_t)1 << 23);
    int64_t h = v >= 0 ? v >> 24 : ~(~v >> 24);
#endif
    return h > 127 ? 127 : (h < -127 ? -127 : (int8_t)h);
}

