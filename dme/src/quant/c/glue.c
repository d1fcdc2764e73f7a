#ifdef __AVR__
#include <avr/pgmspace.h>
#define DME_ROM PROGMEM
#define DME_I8(p) ((int8_t)pgm_read_byte(p))
#define DME_U8(p) ((uint8_t)pgm_read_byte(p))
#define DME_I32(p) ((int32_t)pgm_read_dword(p))
#define DME_U16(p) ((uint16_t)pgm_read_word(p))
/* the next weight, the pointer moved on: one `lpm r, Z+` */
static inline int8_t dme_next_weight(const int8_t **p) {
    uint8_t v;
    const int8_t *z = *p;
    __asm__ ("lpm %0, Z+" : "=r" (v), "+z" (z));
    *p = z;
    return (int8_t)v;
}
#else
static inline int8_t dme_next_weight(const int8_t **p) {
    return *(*p)++;
}
#define DME_ROM
#define DME_I8(p) (*(p))
#define DME_U8(p) (*(p))
#define DME_I32(p) (*(p))
#define DME_U16(p) (*(p))
#endif

/* requantisation runs once per output: a call costs more than the code it saves */
#ifdef __GNUC__
#define DME_INLINE inline __attribute__((always_inline))
#else
#define DME_INLINE inline
#endif

#define DME_IDENTITY 0
#define DME_RELU 1
#define DME_LEAKY 2

