/**
 * @file startup.c
 * @brief Cortex-M4F start-up for the test image: vector table, reset, fault exits.
 *
 * Reset: enable the FPU, copy .data from its load address, zero .bss, run main() and hand its
 * result to the host as the exit status. No C library initialisation is needed: the image uses
 * newlib only for libm and memset/memcpy, which keep no state that must be set up. The symbols
 * come from mps2_an386.ld.
 *
 * Any exception other than reset reports its number by semihosting and exits with status
 * 128 + number, so a fault ends the QEMU run instead of hanging it.
 */
#include "semihost.h"

#include <stdint.h>

extern uint32_t _sidata[]; /* load address of .data (in the code memory) */
extern uint32_t _sdata[], _edata[];
extern uint32_t _sbss[], _ebss[];
extern uint32_t _estack[]; /* initial main stack pointer: top of RAM */

int main(void);
void Reset_Handler(void);
void Fault_Handler(void);

/* System Control Block: Coprocessor Access Control Register. */
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define CPACR_CP10_CP11_FULL (0xFu << 20)

/** A vector table entry: the initial stack pointer or a handler. */
typedef union {
    void (*handler)(void);
    uint32_t *stack;
} fw_vector;

/* The 16 ARMv7-M system entries. The test enables no device interrupt (AN386 has 32), so the
   table stops here; a firmware that uses interrupts appends its handlers. */
#define FW_VECTORS 16u

__attribute__((section(".isr_vector"), used)) const fw_vector fw_vector_table[FW_VECTORS] = {
    [0] = {.stack = _estack},
    [1] = {.handler = Reset_Handler},
    [2] = {.handler = Fault_Handler},  /* NMI */
    [3] = {.handler = Fault_Handler},  /* HardFault */
    [4] = {.handler = Fault_Handler},  /* MemManage */
    [5] = {.handler = Fault_Handler},  /* BusFault */
    [6] = {.handler = Fault_Handler},  /* UsageFault */
    [11] = {.handler = Fault_Handler}, /* SVCall */
    [12] = {.handler = Fault_Handler}, /* DebugMonitor */
    [14] = {.handler = Fault_Handler}, /* PendSV */
    [15] = {.handler = Fault_Handler}, /* SysTick */
};

void Reset_Handler(void)
{
    uint32_t *src = _sidata, *dst;

    /* Code compiled for -mfloat-abi=hard may use FP registers anywhere: enable CP10/CP11
       first, then make sure the write has taken effect before the next instruction. */
    SCB_CPACR |= CPACR_CP10_CP11_FULL;
    __asm__ volatile("dsb\n\tisb" ::: "memory");

    for (dst = _sdata; dst < _edata;) {
        *dst++ = *src++;
    }
    for (dst = _sbss; dst < _ebss;) {
        *dst++ = 0u;
    }
    semihost_exit(main());
}

void Fault_Handler(void)
{
    uint32_t ipsr;
    static char msg[] = "FAULT exception 00\n";
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    ipsr &= 0x1FFu;
    msg[16] = (char)('0' + (int)((ipsr / 10u) % 10u));
    msg[17] = (char)('0' + (int)(ipsr % 10u));
    semihost_write0(msg);
    semihost_exit(128 + (int)ipsr);
}
