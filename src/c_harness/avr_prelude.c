#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <stdint.h>

extern uint8_t _end;
extern uint8_t __stack;

/* before main, fill the RAM above the static data with a pattern */
void paint_stack(void) __attribute__((naked, used, section(".init1")));
void paint_stack(void) {
    uint8_t *p = &_end;
    while (p <= &__stack) *p++ = 0xc5;
}

static uint16_t stack_used(void) {
    const uint8_t *p = &_end;
    uint16_t untouched = 0;
    while (p <= &__stack && *p == 0xc5) { p++; untouched++; }
    return (uint16_t)(&__stack - &_end + 1) - untouched;
}

static void uart_init(void) { UBRR0H = 0; UBRR0L = 3; UCSR0B = (1 << TXEN0); }
static void put(char c) { while (!(UCSR0A & (1 << UDRE0))) {} UDR0 = c; }
static void putu(uint32_t v) {
    char b[11];
    uint8_t i = 10;
    b[i] = 0;
    do { b[--i] = (char)('0' + v % 10); v /= 10; } while (v);
    while (b[i]) put(b[i++]);
}
static void puti(int8_t v) { if (v < 0) { put('-'); putu((uint32_t)(-(int16_t)v)); } else putu((uint32_t)v); }

static volatile uint16_t overflows;
ISR(TIMER1_OVF_vect) { overflows++; }
static void timer_start(void) {
    overflows = 0;
    TCCR1A = 0;
    TCNT1 = 0;
    TIFR1 = (1 << TOV1);
    TIMSK1 = (1 << TOIE1);
    sei();
    TCCR1B = (1 << CS10);
}
static uint32_t timer_stop(void) {
    uint16_t t = TCNT1;
    TCCR1B = 0;
    cli();
    if ((TIFR1 & (1 << TOV1)) && t < 32768) overflows++;
    return ((uint32_t)overflows << 16) | t;
}

