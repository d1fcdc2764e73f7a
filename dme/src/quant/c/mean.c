/* the mean of n int8 values from their sum, rounded half away from zero: (|sum| + n/2) / n,
   the division as a multiplication by 2^16 + r, r = floor(2^(16+l) / n) + 1 - 2^16 with
   l = ceil(log2 n), and a shift by 16 + l. That is exact for every dividend below 2^15
   (|sum| + n/2 is at most 127 * 255 + 127; dme's tests check every n). r, found once per set,
   fits 16 bits, and the shift by 16 is a choice of bytes. */
static uint16_t mean_reciprocal(uint8_t n, uint8_t *l) {
    uint8_t b = 0;
    while ((1u << b) < n) b++;
    *l = b;
    return (uint16_t)((1UL << (16 + b)) / n + 1 - 65536UL);
}

static int8_t mean_of(int16_t sum, uint8_t n, uint16_t r, uint8_t l) {
    uint16_t x = (uint16_t)(sum >= 0 ? sum : -sum) + n / 2;
    uint16_t q = (uint16_t)((uint16_t)(((uint32_t)x * r) >> 16) + x) >> l;
    return sum >= 0 ? (int8_t)q : (int8_t)(-(int16_t)q);
}
