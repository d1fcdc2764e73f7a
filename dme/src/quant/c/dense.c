/* y = act(W x + b), W [dout, din] row-major; two products of int8 values fit int16
   (2 x 127 x 127 = 32258), so they are added in pairs before the wide accumulator */
#if defined(__AVR__) && DME_ACC24 && DME_IDX8
#define DME_PAIR \
    "lpm r24, Z+\n\t" "ld r25, X+\n\t" "muls r24, r25\n\t" "movw r22, r0\n\t" \
    "lpm r24, Z+\n\t" "ld r25, X+\n\t" "muls r24, r25\n\t" "add r22, r0\n\t" "adc r23, r1\n\t" \
    "clr r1\n\t" "add %A[acc], r22\n\t" "adc %B[acc], r23\n\t" "adc %C[acc], r1\n\t" \
    "sbrc r23, 7\n\t" "dec %C[acc]\n\t"
#endif
static void dense(const int8_t *w, const int32_t *b, const dme_mult *m, const dme_mult *mn, const uint8_t *k,
                  dme_idx din, dme_idx dout, uint8_t act, const int8_t *x, int8_t *y) {
    dme_idx o, i;
    for (o = 0; o < dout; o++) {
        const int8_t *xp = x;
        dme_acc acc = (dme_acc)DME_I32(b + o);
#if defined(__AVR__) && DME_ACC24 && DME_IDX8
        /* the same sums in about 12 cycles a product: two products into r23:r22, then the pair
           into the 24-bit accumulator (its top byte decremented for a negative pair: sign
           extension); four products a turn of the loop, then the last pair */
        i = din >> 2;
        if (i) {
            __asm__ volatile (
                "1:\n\t"
                DME_PAIR
                DME_PAIR
                "dec %[n]\n\t"
                "brne 1b\n\t"
                : [acc] "+r" (acc), [n] "+r" (i), "+z" (w), "+x" (xp)
                :
                : "r0", "r22", "r23", "r24", "r25", "memory");
        }
        if (din & 2) {
            __asm__ volatile (
                DME_PAIR
                : [acc] "+r" (acc), "+z" (w), "+x" (xp)
                :
                : "r0", "r22", "r23", "r24", "r25", "memory");
        }
#else
        for (i = din >> 1; i; i--) {
            int16_t pair = (int16_t)(dme_next_weight(&w) * *xp++);
            pair += (int16_t)(dme_next_weight(&w) * *xp++);
            acc += pair;
        }
#endif
        if (din & 1) acc += (int16_t)(dme_next_weight(&w) * *xp);
        if (acc < 0 && act == DME_RELU) y[o] = 0;
#if DME_REQ24
        else if (acc < 0 && act == DME_LEAKY) y[o] = requant24(acc, DME_MULT(mn + o));
        else y[o] = requant24(acc, DME_MULT(m + o));
#else
        else if (acc < 0 && act == DME_LEAKY) y[o] = requant(acc, DME_MULT(mn + o), DME_U8(k + o));
        else y[o] = requant(acc, DME_MULT(m + o), DME_U8(k + o));
#endif
    }
}

